"""The bonds' failure criterion, as the engines import it.  It is defined once, in
:mod:`postprocess.criterion` (the postprocessor, which stands on its own, evaluates the same
criterion on result files; the kit depends on the postprocessor, never the other way round)."""
from postprocess.criterion import (MODE_NAMES, SHEAR, TENSILE, Criterion, envelope, failure_mode,  # noqa: F401
                                   violated)
