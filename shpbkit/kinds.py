"""The model's vocabulary of bodies and interactions (docs/model.md): the codes that
:func:`shpbkit.model.build_model` stores in ``Model.kind`` and ``Model.inter_kind``, and the
lattice's counts of grains and bonds per resolution.  A module of
its own, at the bottom of the kit's core, so that the model and the stability analysis both read
them without importing each other."""

# body kinds
STRIKER, INCIDENT, TRANSMITTED, GRAIN = 0, 1, 2, 3
KIND_NAMES = ("striker", "incident", "transmitted", "grain")
# interaction kinds
LINK, STRIKER_CONTACT, BAR_CONTACT, BOND_AB, BOND_BD, FACE_CONTACT = range(6)
INTERACTION_NAMES = ("bar_link", "striker_contact", "bar_bar_contact", "bond_ab", "bond_bd", "face_contact")


def grain_count(n_side: int) -> int:
    """Grains of the centred square lattice with n_side corner grains per side: n^2 + (n-1)^2."""
    return n_side ** 2 + (n_side - 1) ** 2


def bond_counts(n_side: int):
    """(a-b, b-d) bond counts of the lattice: 4 (n-1)^2 diagonal a-b bonds (four per centre grain) and
    2 (n-1)^2 b-d bonds along x (n rows of corner grains with n-1 pairs each, n-1 rows of centre
    grains with n-2 pairs each)."""
    return 4 * (n_side - 1) ** 2, 2 * (n_side - 1) ** 2
