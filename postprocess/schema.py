"""The kit's one HDF5 result schema: names, units, version, atomic writer and validator.

Schema version 1 (``schema_version = "1"``).  One file per run or lab record.  SI units
everywhere; each dataset carries a ``units`` attribute.

Sign convention (the same in every file, every table and every figure of the kit):
  * x runs along the bar axis from the striker towards the transmitter bar;
  * bar strains (gauge strains, pulses) are tension positive: the incident pulse is negative;
  * interface forces P1, P2 and the specimen's stress and strain are compression positive;
  * a contact's normal force N in failure records is tension positive (as in the criterion).

Root attributes (all files)
  schema_version  "1"
  source          "simulation" | "lab"
  engine          "yade" | "liggghts" | "lab"            engine_version  engine's version string
  kit_version     git commit of the kit (or "unknown")   params          JSON of every parameter, SI
  created         ISO timestamp (the only attribute that differs between identical runs, with
                  wall_time_s)
  command         command line that made the file
  data_sha256     SHA-256 over every dataset (name, type, shape, bytes), written with the file
Simulation files add
  engine_options  JSON of the engine options (shpbkit.engines.EngineOptions), part of a run's identity
  physics_sha256  SHA-256 of the sources that computed the run (shpbkit/fingerprint.py); resume trusts it
  description     the run's name (a sweep row's description)
Lab records add
  lab             JSON of the record's own details (calibration, channels, baseline, detected fronts)
Datasets (N = samples of the signal time base)
  /time                            (N)   s
  /bars/incident_gauge_strain      (N)   -   P/EF at the incident gauge, tension positive
  /bars/transmitted_gauge_strain   (N)   -   same, transmitter bar
Simulation files add
  /interface/P1, /interface/P2     (N)   N   bar-face <-> specimen contact forces, compression +
  /bars/incident_face_x            (N)   m   x of the incident bar's specimen face
  /bars/transmitted_face_x         (N)   m   x of the transmitter bar's specimen face
  /bars/incident_gauge_velocity    (N)   m/s x velocity of the incident gauge link at each whole step
  /bars/transmitted_gauge_velocity (N)   m/s same, transmitter bar (the mean of the link's two elements);
                                             -EF*strain*velocity is the exact energy flux (power, +x)
                                             through the link of the discrete chain (optional: older
                                             files have none)
  /snapshots/time                  (M)   s
  /snapshots/grain_position        (M, G, 2)  m      /snapshots/grain_velocity (M, G, 2) m/s
  /snapshots/grain_rotation        (M, G)     rad
  /snapshots/bond_intact           (M, B)     uint8 (1 = cohesive bond intact)
  /energy/time                     (M)   s   and, all in J:  kinetic_striker, kinetic_incident,
      kinetic_specimen, kinetic_transmitted, elastic_striker, elastic_incident, elastic_specimen,
      elastic_transmitted, elastic_contacts (striker-bar and bar-face contacts), friction_work,
      damping_work, bond_failure_loss, total (sum of all the others; conserved)
  /failures/time (F) s (the time of the force evaluation that found the failure: a time of /time),
      /failures/bond (F) index into /geometry/bond_pairs, /failures/grain1,
      /failures/grain2 (F) grain numbers, /failures/mode (F) 0 = tensile, 1 = shear,
      /failures/N (F) N tension positive, /failures/tau (F) N
  /geometry/grain_initial_position (G, 2) m, /geometry/grain_radius (G) m, /geometry/grain_corner
      (G) uint8, /geometry/bond_pairs (B, 2) grain numbers, /geometry/bond_type (B) 0 = a-b,
      1 = b-d, /geometry/bond_S_t (B) N
Attributes of /geometry (all files; lab records give what they know)
  c0 [m/s], bar_EF [N], bar_area [m^2], bar_E [Pa], bar_density [kg/m^3], bar_diameter [m],
  bar_poisson [-] (lab), incident_gauge_to_face [m], transmitted_gauge_to_face [m],
  specimen_length [m], specimen_area [m^2], and for the discrete chain: element_length [m],
  element_mass [kg], element_stiffness [N/m], n_elements, striker_elements, striker_mass [kg].
Each of these groups also has a JSON attribute "units" naming the unit of its attributes.
Attributes of /run (simulation): dt [s], n_steps, critical_dt [s], wall_time_s [s],
  kn_ab, ks_ab, kn_bd, ks_bd [N/m], S_t [N], c_K, c_S [-], K_target [N/m], F_t_target [N].
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import shutil
import stat
import tempfile
from collections.abc import MutableMapping
from typing import Dict, Iterable, List, Mapping, Optional

import numpy as np

SCHEMA_VERSION = "1"
HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
MODE_NAMES = ("tensile", "shear")
BOND_TYPE_NAMES = ("a-b", "b-d")

SIGNALS = ("bars/incident_gauge_strain", "bars/transmitted_gauge_strain")
REQUIRED = {
    "lab": ("time",) + SIGNALS,
    "simulation": ("time",) + SIGNALS + ("interface/P1", "interface/P2", "bars/incident_face_x",
                                         "bars/transmitted_face_x", "energy/time", "energy/total"),
}
REQUIRED_ATTRS = ("schema_version", "source", "engine", "engine_version", "kit_version", "params")
REQUIRED_GEOMETRY = ("c0", "bar_EF", "incident_gauge_to_face", "transmitted_gauge_to_face",
                     "specimen_length", "specimen_area")
ENERGY_TERMS = ("kinetic_striker", "kinetic_incident", "kinetic_specimen", "kinetic_transmitted",
                "elastic_striker", "elastic_incident", "elastic_specimen", "elastic_transmitted",
                "elastic_contacts", "friction_work", "damping_work", "bond_failure_loss")
# attributes that legitimately differ between two runs of the same case
VOLATILE_ATTRS = ("created", "wall_time_s", "sim_wall_time_s", "command")

UNITS = {
    "time": "s", "bars/incident_gauge_strain": "1", "bars/transmitted_gauge_strain": "1",
    "interface/P1": "N", "interface/P2": "N", "bars/incident_face_x": "m", "bars/transmitted_face_x": "m",
    "bars/incident_gauge_velocity": "m/s", "bars/transmitted_gauge_velocity": "m/s",
    "snapshots/time": "s", "snapshots/grain_position": "m", "snapshots/grain_velocity": "m/s",
    "snapshots/grain_rotation": "rad", "snapshots/bond_intact": "1", "energy/time": "s",
    "failures/time": "s", "failures/bond": "1", "failures/grain1": "1", "failures/grain2": "1",
    "failures/mode": "1", "failures/N": "N", "failures/tau": "N",
    "geometry/grain_initial_position": "m", "geometry/grain_radius": "m", "geometry/grain_corner": "1",
    "geometry/bond_pairs": "1", "geometry/bond_type": "1", "geometry/bond_S_t": "N",
}
UNITS.update({f"energy/{k}": "J" for k in ENERGY_TERMS + ("total",)})
# units of the group attributes, stored with each file as the group's JSON attribute "units"
ATTR_UNITS = {
    "geometry": {"c0": "m/s", "c0_paper": "m/s", "bar_EF": "N", "bar_area": "m^2", "bar_E": "Pa",
                 "bar_density": "kg/m^3", "bar_diameter": "m", "bar_length": "m", "bar_poisson": "1",
                 "incident_gauge_to_face": "m", "transmitted_gauge_to_face": "m", "specimen_length": "m",
                 "specimen_area": "m^2", "specimen_mass": "kg", "specimen_diameter": "m", "grain_spacing": "m",
                 "grain_diameter": "m", "element_length": "m", "element_mass": "kg", "element_stiffness": "N/m",
                 "n_elements": "1", "striker_elements": "1", "striker_mass": "kg", "striker_length": "m",
                 "incident_start": "s", "reflected_start": "s", "transmitted_start": "s",
                 "incident_duration": "s", "pulse_threshold": "1",
                 # lab records (postprocess/lab, docs/lab-format.md)
                 "incident_bar_length": "m", "transmitted_bar_length": "m", "window_length": "s",
                 "peak_smoothing": "s", "rate_span_strain_start": "1", "rate_span_strain_end": "1",
                 "rate_span_time_start": "s", "rate_span_time_end": "s"},
    "run": {"dt": "s", "critical_dt": "s", "n_steps": "1", "snapshot_every": "1", "wall_time_s": "s",
            "sim_wall_time_s": "s", "kn_ab": "N/m", "ks_ab": "N/m", "kn_bd": "N/m", "ks_bd": "N/m", "S_t": "N",
            "c_K": "1", "c_S": "1", "K_target": "N/m", "F_t_target": "N", "mpi_processes": "1",
            "max_unbonded_grain_overlap": "m", "face_atom_radius": "m", "contact_admission_delay_steps": "1",
            "bond_shear_stiffness_used": "N/m", "grain_inertia_factor": "1"},
}


class PostprocessError(ValueError):
    """Base of the postprocessor's errors: a user's mistake (``user_error``), reported in one line."""
    user_error = True


class SchemaError(PostprocessError):
    """A file is not a valid kit result file; the message says what is wrong."""


# ------------------------------------------------------------------------------------------------
# writing
# ------------------------------------------------------------------------------------------------
def pid_alive(pid: int) -> bool:
    """True if a process with this id exists (also one of another user)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def part_name(path: str) -> str:
    """Prefix of the temporary files of a writer of ``path``: ``.NAME.PID.`` (the writer's pid, so that
    the leftovers of a killed writer can be told from those of a writer still at work)."""
    return f".{os.path.basename(path)}.{os.getpid()}."


def clean_parts(folder: str, name: Optional[str] = None) -> List[str]:
    """Remove the temporary ``.NAME.PID.RANDOM.part`` files and folders that this kit's writers left
    in ``folder`` when they were killed midway (PID no longer running; only those of ``name`` if
    given); returns their names.  Those of a writer still running are left alone."""
    gone = []
    try:
        entries = os.listdir(folder)
    except OSError:
        return gone
    for e in entries:
        if not (e.startswith(".") and e.endswith(".part")):
            continue
        parts = e[1:-5].split(".")          # NAME..., PID, RANDOM (mkstemp's part has no dot)
        pid = int(parts[-2]) if len(parts) >= 3 and parts[-2].isdigit() else None
        if pid is None or (name is not None and not e.startswith(f".{name}.")):
            continue
        if pid == os.getpid() or pid_alive(pid):
            continue
        full = os.path.join(folder, e)
        try:
            if os.path.isdir(full) and not os.path.islink(full):
                shutil.rmtree(full)
            else:
                os.unlink(full)
            gone.append(e)
        except OSError:
            pass
    return gone


def clean_dead_folders(base: str, prefix: str) -> List[str]:
    """Remove the folders ``PREFIXPID-*`` in ``base`` that processes no longer running left behind
    (a killed packer's or LIGGGHTS run's private folder); only real folders this user owns, never
    this process's; returns their names."""
    gone = []
    try:
        names = os.listdir(base)
    except OSError:
        return gone
    for n in names:
        pid = n[len(prefix):].split("-", 1)[0]
        if not n.startswith(prefix) or not pid.isdigit() or int(pid) == os.getpid() or pid_alive(int(pid)):
            continue
        full = os.path.join(base, n)
        try:
            ok = os.path.isdir(full) and not os.path.islink(full) and os.stat(full).st_uid == os.getuid()
        except OSError:
            continue
        if ok:
            shutil.rmtree(full, ignore_errors=True)
            gone.append(n)
    return gone


def _ordinary_mode(fd: int) -> None:
    """mkstemp makes 0600; a result or summary file is an ordinary file (0666 less the umask)."""
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)


# the longest path and path component the kit writes (Linux PATH_MAX, NAME_MAX)
PATH_MAX, NAME_MAX = 4095, 255


class TargetError(PostprocessError):
    """A path the kit would write or read is not allowed (a device, a FIFO, a folder, too long)."""


def file_kind(mode: int) -> str:
    """What a stat mode is, in words ("a character device", "a FIFO (named pipe)", ...)."""
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISREG, "a regular file")):
        if test(mode):
            return name
    return "not a regular file"


def _check_length(path: str, field: Optional[str]) -> None:
    short = path[:60] + ("..." if len(path) > 60 else "")
    who = f"{field} {short!r}" if field else short
    b = os.fsencode(path)
    if len(b) > PATH_MAX:
        raise TargetError(f"{who}: a path of {len(b)} bytes is not allowed: expected at most {PATH_MAX} bytes")
    longest = max(b.split(b"/"), key=len)
    if len(longest) > NAME_MAX:
        raise TargetError(f"{who}: a path component of {len(longest)} bytes is not allowed: expected at most "
                          f"{NAME_MAX} bytes")


def check_target(path: str, field: Optional[str] = None) -> str:
    """Refuse a file the kit would write (replace) that exists and is not a regular file (a device
    node, a FIFO, a socket, a folder; a link is judged by what it points to): the kit only ever
    replaces regular files.  ``field`` names the option in the message (e.g. "--out").  Returns
    the absolute path."""
    _check_length(path, field)
    full = os.path.abspath(path)
    try:
        st = os.stat(full)
    except FileNotFoundError:
        return full
    except OSError:
        return full       # the writer itself says why (permission denied ...)
    if not stat.S_ISREG(st.st_mode):
        who = f"{field} {path!r}" if field else path
        raise TargetError(f"{who}: exists and is {file_kind(st.st_mode)}, not allowed: expected a new file name or "
                          f"a regular file to replace (the kit never writes over anything else)")
    return full


def check_input(path: str, field: Optional[str] = None, error=None) -> str:
    """Refuse an input that is not a regular file (a FIFO would hang the reader, a device has no
    end): one line naming ``field``.  ``error``: the exception class (default TargetError)."""
    error = error or TargetError
    who = f"{field} {path!r}" if field else str(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{who}: no such file") from None
    except OSError as e:
        raise error(f"{who}: cannot be read ({e.strerror})") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{who}: is a folder, not allowed: expected a regular file") from None
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{who}: is {file_kind(st.st_mode)}, not allowed: expected a regular file")
    return path


def check_distinct(named, error=None) -> None:
    """Refuse one file given for two roles: ``named`` is (option, path) pairs, e.g. the incident and
    the transmitted bar's records, or an input and --out (which would replace it)."""
    error = error or TargetError
    seen = {}
    for field, path in named:
        try:
            st = os.stat(path)
        except (OSError, TypeError, ValueError):
            continue
        k = (st.st_dev, st.st_ino)
        if k in seen and seen[k][0] != field:
            raise error(f"{field} {path!r}: is the same file as {seen[k][0]} {seen[k][1]!r}, not allowed: expected "
                        f"a file of its own for each")
        seen.setdefault(k, (field, path))


def atomic_bytes(path: str, data: bytes) -> str:
    """Write ``path`` atomically: a temporary file in the same folder, fsync, rename; ordinary
    permissions.  On any error (a full disk: OSError ENOSPC) the temporary file is removed and
    ``path`` is left as it was.  A ``path`` that exists and is not a regular file (a device node,
    a FIFO, a folder) is refused (:func:`check_target`): renaming over it would replace it."""
    path = check_target(path)
    folder = os.path.dirname(path)
    os.makedirs(folder, exist_ok=True)
    clean_parts(folder)
    fd, tmp = tempfile.mkstemp(prefix=part_name(path), suffix=".part", dir=folder)
    try:
        _ordinary_mode(fd)
        view = memoryview(data)
        while view:
            n = os.write(fd, view)
            view = view[n:]
        os.fsync(fd)
        os.close(fd)
        fd = -1
        os.replace(tmp, path)
    except BaseException:
        if fd >= 0:
            os.close(fd)
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_text(path: str, text: str) -> str:
    """:func:`atomic_bytes` of UTF-8 text."""
    return atomic_bytes(path, text.encode("utf-8"))


@contextlib.contextmanager
def staging(out: str):
    """A temporary folder inside ``out`` for a command's outputs; on success each file in it
    replaces its namesake in ``out`` (rename: atomic per file), on failure it is removed and ``out``
    is left as it was (and removed again if this call created it and it is empty).  ``out`` must
    not be a file."""
    _check_length(out, "--out")
    out = os.path.abspath(out)
    if os.path.exists(out) and not os.path.isdir(out):
        raise PostprocessError(f"--out {out}: is a file, not a folder")
    created = not os.path.exists(out)
    os.makedirs(out, exist_ok=True)
    clean_parts(out)
    tmp = tempfile.mkdtemp(prefix=f".out.{os.getpid()}.", suffix=".part", dir=out)
    try:
        yield tmp
        for root, dirs, files in os.walk(tmp):      # nothing moves if one target may not be replaced
            rel = os.path.relpath(root, tmp)
            for f in files:
                check_target(os.path.join(out if rel == "." else os.path.join(out, rel), f))
        for root, dirs, files in os.walk(tmp):
            rel = os.path.relpath(root, tmp)
            dest = out if rel == "." else os.path.join(out, rel)
            os.makedirs(dest, exist_ok=True)
            for f in files:
                os.replace(os.path.join(root, f), os.path.join(dest, f))
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if created:
            try:
                os.rmdir(out)
            except OSError:
                pass
        raise
    shutil.rmtree(tmp, ignore_errors=True)


def inside(folder: str, name) -> Optional[str]:
    """The real path of ``name`` (a path read from a file) if it lies inside ``folder`` (links
    resolved), else None: no path read from a file may lead out of the folder it belongs to."""
    if not isinstance(name, str) or not name or "\0" in name or os.path.isabs(name):
        return None
    base = os.path.realpath(folder)
    full = os.path.realpath(os.path.join(base, name))
    return full if full.startswith(base + os.sep) else None


CHECKSUM_BLOCK = 8 * 2 ** 20      # bytes read at a time by data_checksum


def data_checksum(f, bounded: bool = True) -> str:
    """SHA-256 over every dataset of an open h5py file: name, dtype, shape and bytes, in name order.
    Stored at write time as the root attribute ``data_sha256``; a file whose data were edited
    afterwards no longer matches it.  ``bounded`` (a file read from disk, e.g. by a sweep's resume
    check): the declared sizes of all its datasets, also those the schema does not name, may sum
    to at most :func:`max_read_bytes` (SchemaError otherwise), and each is read in blocks of
    CHECKSUM_BLOCK bytes, so the memory used stays small whatever the file declares."""
    import h5py
    h = hashlib.sha256()
    names = []
    f.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
    if bounded:
        total = sum(float(np.prod(f[n].shape, dtype=np.float64)) * f[n].dtype.itemsize for n in names)
        if total > max_read_bytes():
            raise SchemaError(f"{getattr(f, 'filename', '?')}: its datasets declare {total / 2 ** 20:.0f} MiB of "
                              f"data, more than the {max_read_bytes() / 2 ** 20:.0f} MiB the kit reads from one "
                              f"file (set SHPB_MAX_READ_BYTES to allow more)")
    for n in sorted(names):
        d = f[n]
        h.update(f"{n}|{d.dtype.str}|{tuple(d.shape)}|".encode())
        if d.shape and d.shape[0] > 1 and d.dtype.kind in "biuf":
            row = max(1, int(np.prod(d.shape[1:], dtype=np.float64)) * d.dtype.itemsize)
            step = max(1, CHECKSUM_BLOCK // row)
            for i in range(0, d.shape[0], step):
                h.update(np.ascontiguousarray(d[i:i + step]).tobytes())
        else:
            h.update(np.ascontiguousarray(d[()]).tobytes())
    return h.hexdigest()


def write_result(path: str, datasets: Mapping[str, np.ndarray], attrs: Mapping[str, object],
                 group_attrs: Mapping[str, Mapping[str, object]] | None = None) -> str:
    """Write a result file atomically (:func:`atomic_bytes`): built in memory, then a temporary
    file in the same folder, fsync, rename.  A full disk gives OSError "No space left on device"
    and leaves no file behind.

    ``datasets`` maps 'group/name' -> array; ``attrs`` are root attributes (dicts are stored as
    JSON); ``group_attrs`` maps group -> attributes.  Datasets are written without timestamps
    and with a fixed chunking/compression so identical inputs give identical bytes (apart from
    the volatile attributes).  The root attribute ``data_sha256`` (:func:`data_checksum`) is
    added."""
    import h5py

    path = os.path.abspath(path)
    with h5py.File(f"mem-{os.getpid()}-{id(datasets)}.h5", "w", driver="core", backing_store=False,
                   track_order=True) as f:
        for k, v in attrs.items():
            f.attrs[k] = _attr(v)
        for name in sorted(datasets):
            arr = np.asarray(datasets[name])
            kw = {}
            if arr.size > 4096:
                kw = dict(compression="gzip", compression_opts=4, shuffle=True)
            ds = f.create_dataset(name, data=arr, track_times=False, **kw)
            if name in UNITS:
                ds.attrs["units"] = UNITS[name]
        for g, ga in (group_attrs or {}).items():
            grp = f.require_group(g)
            for k, v in ga.items():
                grp.attrs[k] = _attr(v)
            if g in ATTR_UNITS:
                grp.attrs["units"] = _attr({k: ATTR_UNITS[g][k] for k in ga if k in ATTR_UNITS[g]})
        f.attrs["data_sha256"] = data_checksum(f, bounded=False)
        f.flush()
        image = f.id.get_file_image()
    return atomic_bytes(path, image)


def _attr(v):
    if isinstance(v, (dict, list, tuple)):
        return json.dumps(v, sort_keys=True)
    if v is None:
        return "null"
    return v


# ------------------------------------------------------------------------------------------------
# reading and validation
# ------------------------------------------------------------------------------------------------
# The most the reader loads from one file (sum of the declared sizes of the datasets it reads);
# a real run is a few MB.  Environment variable SHPB_MAX_READ_BYTES overrides it.
MAX_READ_BYTES = 512 * 2 ** 20
# The most samples of /time the analysis takes (it makes a few dozen arrays of that length, and
# FFTs of twice it): 2^22 = 4.2 million, e.g. 0.42 s of a lab record at 10 MHz; a simulation has
# ~10^4.  Environment variable SHPB_MAX_SAMPLES overrides it.
MAX_SAMPLES = 2 ** 22
# what each dataset's shape must be, in the symbols of the time bases and counts:
#   N samples of /time, Me of /energy/time, M of /snapshots/time, G grains, B bonds, F failures
SHAPES = {"time": ("N",), "bars/incident_gauge_strain": ("N",), "bars/transmitted_gauge_strain": ("N",),
          "interface/P1": ("N",), "interface/P2": ("N",), "bars/incident_face_x": ("N",),
          "bars/transmitted_face_x": ("N",), "bars/incident_gauge_velocity": ("N",),
          "bars/transmitted_gauge_velocity": ("N",),
          "snapshots/time": ("M",), "snapshots/grain_position": ("M", "G", 2),
          "snapshots/grain_velocity": ("M", "G", 2),
          "snapshots/grain_rotation": ("M", "G"), "snapshots/bond_intact": ("M", "B"),
          "energy/time": ("Me",),
          "failures/time": ("F",), "failures/bond": ("F",), "failures/grain1": ("F",), "failures/grain2": ("F",),
          "failures/mode": ("F",), "failures/N": ("F",), "failures/tau": ("F",),
          "geometry/grain_initial_position": ("G", 2), "geometry/grain_radius": ("G",), "geometry/grain_corner": ("G",),
          "geometry/bond_pairs": ("B", 2), "geometry/bond_type": ("B",), "geometry/bond_S_t": ("B",)}
SHAPES.update({f"energy/{k}": ("Me",) for k in ENERGY_TERMS + ("total",)})
# the dataset that fixes each symbol, in the order they are looked for
SYMBOL_SOURCE = {"N": ("time",), "Me": ("energy/time",), "M": ("snapshots/time",),
                 "G": ("geometry/grain_radius", "geometry/grain_initial_position", "snapshots/grain_position"),
                 "B": ("geometry/bond_pairs", "geometry/bond_type", "snapshots/bond_intact"),
                 "F": ("failures/time",)}
# the time base each group's datasets belong to (a dataset present without its time base is refused)
TIME_BASE = {"bars/": "time", "interface/": "time", "energy/": "energy/time", "snapshots/": "snapshots/time",
             "failures/": "failures/time"}
# groups whose datasets come together (one record per row): all of them or none
COMPLETE_GROUPS = {"failures": ("failures/time", "failures/bond", "failures/grain1", "failures/grain2",
                                "failures/mode", "failures/N", "failures/tau")}
# datasets of indices: (the dataset they index, or None for any source of the count; the count)
INDEXES = {"failures/grain1": ("geometry/grain_initial_position", "G"),
           "failures/grain2": ("geometry/grain_initial_position", "G"),
           "failures/bond": ("geometry/bond_pairs", "B"), "geometry/bond_pairs": (None, "G")}
POSITIVE_GEOMETRY = ("c0", "bar_EF", "incident_gauge_to_face", "transmitted_gauge_to_face", "specimen_length",
                     "specimen_area", "element_length", "element_mass", "element_stiffness", "n_elements",
                     "striker_elements", "striker_mass")
INTEGER_GEOMETRY = ("n_elements", "striker_elements")


def max_samples() -> int:
    v = os.environ.get("SHPB_MAX_SAMPLES")
    try:
        return int(v) if v else MAX_SAMPLES
    except ValueError:
        return MAX_SAMPLES


def max_read_bytes() -> int:
    v = os.environ.get("SHPB_MAX_READ_BYTES")
    try:
        return int(v) if v else MAX_READ_BYTES
    except ValueError:
        return MAX_READ_BYTES


def _number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _check_attrs(path: str, where: str, attrs, names, positive=(), integer=()) -> None:
    for k in names:
        if k not in attrs:
            continue
        v = _plain(attrs[k])
        if isinstance(v, np.ndarray) and v.shape == ():
            v = v.item()
        if v == "null":           # a None stored by the writer: the attribute is not known
            continue
        if not _number(v) or not math.isfinite(float(v)):
            raise SchemaError(f"{path}: {where} attribute {k} = {v!r} is not allowed: expected a finite number"
                              + (" > 0" if k in positive else ""))
        if k in positive and not float(v) > 0:
            raise SchemaError(f"{path}: {where} attribute {k} = {v!r} is not allowed: expected a finite number > 0")
        if k in integer and float(v) != int(float(v)):
            raise SchemaError(f"{path}: {where} attribute {k} = {v!r} is not allowed: expected a whole number")


def check_params(params, where: str) -> Dict:
    """``params`` (parsed JSON) must be an object of numbers (finite), strings, booleans or null."""
    if not isinstance(params, dict):
        raise SchemaError(f"{where}: params is a JSON {type(params).__name__}, expected an object of "
                          f"parameter values")
    for k, v in params.items():
        ok = v is None or isinstance(v, (str, bool)) or (isinstance(v, (int, float)) and math.isfinite(v))
        if not ok:
            raise SchemaError(f"{where}: params[{k!r}] = {v!r} is not allowed: expected a finite number, a "
                              f"string, true/false or null")
    return params


def _layout(path: str, f) -> Dict[str, tuple]:
    """Shapes of the schema-named datasets present, checked against the file's own time bases and
    counts (module docstring) before anything is read; refuses non-numeric data and files that
    declare more than :func:`max_read_bytes`."""
    import h5py
    present = {}
    for name in SHAPES:
        if name in f:
            obj = f[name]
            if not isinstance(obj, h5py.Dataset):
                raise SchemaError(f"{path}: /{name} is a group, expected a dataset")
            if obj.dtype.kind not in "biuf":
                raise SchemaError(f"{path}: /{name} holds {obj.dtype} data, expected numbers")
            present[name] = tuple(obj.shape)
    sym = {}
    for s, sources in SYMBOL_SOURCE.items():
        for src in sources:
            if src in present:
                pos = SHAPES[src].index(s)
                if len(present[src]) == len(SHAPES[src]):
                    sym[s] = present[src][pos]
                break
    for name in present:
        for prefix, base in TIME_BASE.items():
            if name.startswith(prefix) and base not in present:
                raise SchemaError(f"{path}: /{name} is present without its time base /{base}")
    for name, shape in present.items():
        want = tuple(sym.get(d, d) if isinstance(d, str) else d for d in SHAPES[name])
        if shape != want:
            names = ", ".join(f"{k} = {v}" for k, v in sym.items())
            raise SchemaError(f"{path}: /{name} has shape {shape}, expected {want} from the file's own time "
                              f"bases and counts ({names})")
    for prefix, members in COMPLETE_GROUPS.items():
        have = [m for m in members if m in present]
        if have and len(have) != len(members):
            raise SchemaError(f"{path}: /{prefix} is incomplete: missing "
                              f"{', '.join('/' + m for m in members if m not in present)} (all or none)")
    for name, (need, s_) in INDEXES.items():
        if name not in present:
            continue
        if need is not None and need not in present or s_ not in sym:
            raise SchemaError(f"{path}: /{name} refers to {'grains' if s_ == 'G' else 'bonds'}, but the file has no "
                              f"/{need or SYMBOL_SOURCE[s_][0]}")
        if f[name].dtype.kind not in "iu":
            raise SchemaError(f"{path}: /{name} holds {f[name].dtype} data, expected whole numbers (indices)")
        if int(np.prod(present[name], dtype=np.float64)) <= max_read_bytes() // 8:
            x = f[name][()]
            if x.size and (int(x.min()) < 0 or int(x.max()) >= sym[s_]):
                raise SchemaError(f"{path}: /{name} holds indices from {int(x.min())} to {int(x.max())}, expected 0 "
                                  f"to {sym[s_] - 1}")
    if sym.get("N", 0) < 1:
        raise SchemaError(f"{path}: /time is empty")
    if sym["N"] > max_samples():
        raise SchemaError(f"{path}: /time declares {sym['N']} samples, more than the {max_samples()} the analysis "
                          f"handles in bounded memory (set SHPB_MAX_SAMPLES to allow more)")
    if "M" in sym and sym["M"] > sym["N"]:
        raise SchemaError(f"{path}: /snapshots/time has {sym['M']} samples, more than /time ({sym['N']})")
    if "Me" in sym and sym["Me"] > sym["N"]:
        raise SchemaError(f"{path}: /energy/time has {sym['Me']} samples, more than /time ({sym['N']})")
    if "F" in sym and "B" in sym and sym["F"] > sym["B"]:
        raise SchemaError(f"{path}: /failures has {sym['F']} failures of {sym['B']} bonds (a bond fails once)")
    total = sum(int(np.prod(shape, dtype=np.float64)) * f[n].dtype.itemsize for n, shape in present.items())
    limit = max_read_bytes()
    if total > limit:
        raise SchemaError(f"{path}: its datasets declare {total / 2 ** 20:.0f} MiB of data, more than the "
                          f"{limit / 2 ** 20:.0f} MiB the reader loads from one file (set SHPB_MAX_READ_BYTES to "
                          f"allow more)")
    return present


def validate(path: str) -> Dict[str, tuple]:
    """Raise SchemaError with one clear message if ``path`` is not a valid result file; returns the
    shapes of its schema-named datasets.  Reads attributes and shapes only, no data."""
    if not os.path.exists(path):
        raise SchemaError(f"{path}: no such file")
    if os.path.isdir(path):
        raise SchemaError(f"{path}: is a folder, not a result file")
    check_input(path, error=SchemaError)     # a FIFO or a device: refused, never opened
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError as e:
        raise SchemaError(f"{path}: cannot be read ({e.strerror})") from None
    if head != HDF5_MAGIC:
        raise SchemaError(f"{path}: not an HDF5 file (it does not start with the HDF5 signature)")
    import h5py
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise SchemaError(f"{path}: HDF5 file cannot be opened ({e})") from None
    with f:
        try:
            return _validate_open(path, f)
        except SchemaError:
            raise
        except (OSError, KeyError, ValueError, TypeError, RuntimeError) as e:
            raise SchemaError(f"{path}: HDF5 structure cannot be read ({type(e).__name__}: {e})") from None


# the most links the structure check walks in one file (a real result has about 60)
MAX_LINKS = 100000


def check_self_contained(path: str, f) -> None:
    """Refuse a file whose data are not all inside it: external links, datasets with external
    storage (raw data in other files) and virtual datasets (mapped from other files or datasets).
    The kit writes none of them; followed, they would copy any local file into an export, or hang
    on a FIFO.  Walks every group once (hard links only; soft links point inside the file)."""
    import h5py
    seen = set()
    stack = [("", f)]
    count = 0
    while stack:
        prefix, g = stack.pop()
        info = h5py.h5o.get_info(g.id)
        addr = getattr(info, "addr", None)
        if addr is None:           # HDF5 1.12: object tokens instead of addresses
            addr = getattr(info, "token", None) or g.name
        if addr in seen:
            continue
        seen.add(addr)
        for name in g:
            count += 1
            if count > MAX_LINKS:
                raise SchemaError(f"{path}: holds more than {MAX_LINKS} links, not allowed: expected a kit result "
                                  f"file (about 60 datasets)")
            full = f"{prefix}/{name}"
            link = g.get(name, getlink=True)
            if isinstance(link, h5py.ExternalLink):
                raise SchemaError(f"{path}: {full} is an external link (to {link.filename}:{link.path}), not "
                                  f"allowed: expected data stored in the file itself")
            if not isinstance(link, h5py.HardLink):
                continue
            obj = g.get(name)
            if isinstance(obj, h5py.Group):
                stack.append((full, obj))
            elif isinstance(obj, h5py.Dataset):
                if obj.is_virtual:
                    raise SchemaError(f"{path}: {full} is a virtual dataset, not allowed: expected data stored "
                                      f"in the file itself")
                if obj.external:
                    raise SchemaError(f"{path}: {full} keeps its data in external file(s) "
                                      f"({', '.join(str(e[0]) for e in obj.external[:3])}), not allowed: expected "
                                      f"data stored in the file itself")


def _validate_open(path, f) -> Dict[str, tuple]:
    check_self_contained(path, f)
    missing = [a for a in REQUIRED_ATTRS if a not in f.attrs]
    if missing:
        raise SchemaError(f"{path}: missing root attribute(s) {', '.join(missing)}")
    ver = _str(f.attrs["schema_version"])
    if ver != SCHEMA_VERSION:
        raise SchemaError(f"{path}: schema_version is {ver!r}; this kit reads version {SCHEMA_VERSION!r}")
    source = _str(f.attrs["source"])
    if source not in REQUIRED:
        raise SchemaError(f"{path}: source is {source!r}; expected one of {', '.join(REQUIRED)}")
    miss = [d for d in REQUIRED[source] if d not in f]
    if miss:
        raise SchemaError(f"{path}: missing dataset(s) {', '.join('/' + d for d in miss)}")
    if "geometry" not in f:
        raise SchemaError(f"{path}: missing group /geometry")
    miss = [a for a in REQUIRED_GEOMETRY if a not in f["geometry"].attrs]
    if miss:
        raise SchemaError(f"{path}: missing /geometry attribute(s) {', '.join(miss)}")
    present = _layout(path, f)
    g = f["geometry"].attrs
    _check_attrs(path, "/geometry", g, [k for k in ATTR_UNITS["geometry"] if k != "incident_start_source"],
                 positive=POSITIVE_GEOMETRY, integer=INTEGER_GEOMETRY)
    if "run" in f:
        _check_attrs(path, "/run", f["run"].attrs, list(ATTR_UNITS["run"]))
    try:
        params = json.loads(_str(f.attrs["params"]))
    except ValueError:
        raise SchemaError(f"{path}: root attribute params is not JSON") from None
    except RecursionError:
        raise SchemaError(f"{path}: root attribute params is JSON nested too deeply, not allowed: expected an "
                          f"object of parameter values") from None
    check_params(params, path)
    return present


def _str(v):
    return v.decode() if isinstance(v, bytes) else str(v)


class Result(MutableMapping):
    """A loaded result file: 'attrs', 'geometry', 'run', 'params', 'path' in memory, and every
    schema-named dataset under its 'group/name' key, read from the file when first asked for
    (then kept).  Datasets the schema does not name are never read."""

    def __init__(self, path: str, shapes: Mapping[str, tuple], head: Dict):
        self._path = path
        self._lazy = dict(shapes)
        self._data: Dict = dict(head)

    def __getitem__(self, key):
        if key in self._data:
            return self._data[key]
        if key in self._lazy:
            import h5py
            try:
                with h5py.File(self._path, "r") as f:
                    v = f[key][()]
            except (OSError, KeyError, ValueError, RuntimeError) as e:
                raise SchemaError(f"{self._path}: /{key} cannot be read ({e})") from None
            self._data[key] = v
            return v
        raise KeyError(key)

    def __setitem__(self, key, value):
        self._lazy.pop(key, None)
        self._data[key] = value

    def __delitem__(self, key):
        found = key in self._data or key in self._lazy
        self._data.pop(key, None)
        self._lazy.pop(key, None)
        if not found:
            raise KeyError(key)

    def __iter__(self):
        return iter(list(self._data) + [k for k in self._lazy if k not in self._data])

    def __len__(self):
        return len(set(self._data) | set(self._lazy))

    def __contains__(self, key):
        return key in self._data or key in self._lazy


def read_result(path: str) -> Result:
    """Validate a result file and return it as a :class:`Result`: attributes at once, each
    schema-named dataset when first used (so ``./shpb summary`` never reads the snapshots), never
    more than the declared sizes checked by :func:`validate`."""
    import h5py

    shapes = validate(path)
    head: Dict = {}
    with h5py.File(path, "r") as f:
        head["attrs"] = {k: _plain(v) for k, v in f.attrs.items()}
        head["params"] = json.loads(head["attrs"]["params"])
        for g in ("geometry", "run"):
            head[g] = {k: _plain(v) for k, v in f[g].attrs.items()} if g in f else {}
    head["path"] = path
    return Result(path, shapes, head)


def _plain(v):
    if isinstance(v, bytes):
        return v.decode(errors="replace")
    if isinstance(v, np.generic):
        return v.item()
    return v


def compare_files(a: str, b: str, ignore_attrs: Iterable[str] = VOLATILE_ATTRS) -> list:
    """List of differences between two result files (datasets bitwise, attributes by value)."""
    import h5py

    diffs = []
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        def walk(ga, gb, prefix):
            ka, kb = set(ga.keys()), set(gb.keys())
            for k in sorted(ka ^ kb):
                diffs.append(f"{prefix}{k}: only in one file")
            for k in sorted(set(ga.attrs) | set(gb.attrs)):
                if k in ignore_attrs:
                    continue
                va, vb = ga.attrs.get(k), gb.attrs.get(k)
                if not np.array_equal(np.asarray(va), np.asarray(vb)):
                    diffs.append(f"{prefix}@{k}: {va!r} != {vb!r}")
            for k in sorted(ka & kb):
                oa, ob = ga[k], gb[k]
                if isinstance(oa, h5py.Group):
                    walk(oa, ob, prefix + k + "/")
                elif not np.array_equal(oa[()], ob[()]):
                    diffs.append(f"{prefix}{k}: data differ")
        walk(fa, fb, "/")
    return diffs
