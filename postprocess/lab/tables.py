"""Reading the tables labs export: delimited text (any delimiter, header, scope preamble, legacy
encodings such as GBK) and Excel workbooks (openpyxl).  See docs/lab-format.md §1."""
from __future__ import annotations

import csv
import os
import re
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

from .common import DELIMITERS, LabRecordError


# ================================================================================================
# tables
# ================================================================================================
@dataclass
class Table:
    """A delimited text table: data rows as strings, the header (if any) and text metadata."""
    path: str
    rows: List[List[str]]           # data rows (cells as strings)
    lines: List[int]                # 1-based line number of each data row
    ncols: int
    names: Optional[List[str]]      # header names, or None
    numeric: List[int]              # 0-based indices of the columns that hold numbers
    delimiter: str                  # as detected ("whitespace" for runs of blanks)
    decimal_comma: bool = False
    metadata: Dict[str, str] = field(default_factory=dict)
    notes: List[str] = field(default_factory=list)    # what was noticed while reading (dropped rows ...)
    encoding: Optional[str] = None                     # text encoding used (None for workbooks)
    text_rows: Optional[List[str]] = None              # the data rows as text (text tables), for fast parsing
    time_base: Optional[Tuple[float, float]] = None    # (t0, dt) from header rows (HopPyBar .raw), in file units
    split_char: Optional[str] = None                   # their delimiter (None: runs of blanks)
    _fast: Dict[int, np.ndarray] = field(default_factory=dict, repr=False)

    def all_rows(self) -> List[List[str]]:
        """The data rows split into cells (split on first use for long files)."""
        if self.rows is None:
            self.rows = _split_rows(self.text_rows, self.split_char)
        return self.rows

    def _parse_numeric(self) -> None:
        """All numeric columns at once with numpy's parser; left empty (the careful path then
        reads them cell by cell and names a bad line) when it does not read them cleanly."""
        self._fast = {}
        if self.text_rows is None or self.decimal_comma or not self.numeric:
            return
        try:
            arr = np.loadtxt(self.text_rows, delimiter=self.split_char, usecols=self.numeric, quotechar='"',
                             comments=None, ndmin=2, dtype=float)
        except (ValueError, TypeError, IndexError):
            return
        if arr.shape == (len(self.lines), len(self.numeric)):
            self._fast = {j: arr[:, k].copy() for k, j in enumerate(self.numeric)}

    def describe_columns(self) -> str:
        if self.names:
            return ", ".join(f"{i + 1}={n!r}" for i, n in enumerate(self.names))
        return f"1..{self.ncols} (no header row)"

    def index(self, spec, role: str) -> int:
        """0-based index of the column ``spec`` (1-based number or header name) for ``role``."""
        s = str(spec).strip()
        if re.fullmatch(r"[+-]?\d+", s):
            k = int(s)
            if not 1 <= k <= self.ncols:
                raise LabRecordError(f"{self.path}: {role} column {k} does not exist: the table has "
                                     f"columns 1..{self.ncols} (numbers count from 1)")
            return k - 1
        if not self.names:
            raise LabRecordError(f"{self.path}: {role} column {s!r} given by name, but the table has no "
                                 f"header row: pick columns by number 1..{self.ncols}")
        want = _norm_name(s)
        hits = [i for i, n in enumerate(self.names) if _norm_name(n) == want]
        if len(hits) != 1:
            what = "no" if not hits else "more than one"
            raise LabRecordError(f"{self.path}: {what} column named {s!r} for the {role}; the columns are "
                                 f"{self.describe_columns()}")
        return hits[0]

    def label(self, j: int) -> str:
        return f"column {j + 1}" + (f" ({self.names[j]!r})" if self.names and self.names[j] else "")

    def column(self, j: int, role: str) -> np.ndarray:
        """Column ``j`` (0-based) as floats; a missing or non-numeric cell is an error naming its line."""
        if not self._fast and j in self.numeric:
            self._parse_numeric()
        if j in self._fast:
            x = self._fast[j]
            bad = ~np.isfinite(x)
            if bad.any():
                ln = self.lines[int(np.flatnonzero(bad)[0])]
                raise LabRecordError(f"{self.path} line {ln}: {role} {self.label(j)} is not a finite number")
            return x.copy()
        rows = self.all_rows()
        if min(map(len, rows)) > j:
            cells = [r[j] for r in rows]
        else:
            cells = [r[j] if j < len(r) else "" for r in rows]
        if self.decimal_comma:
            cells = [c.replace(",", ".") for c in cells]
        try:
            x = np.array(cells, dtype=float)
        except ValueError:
            for c, ln in zip(cells, self.lines):
                try:
                    float(c)
                except ValueError:
                    val = repr(c) if c.strip() else "an empty cell"
                    raise LabRecordError(f"{self.path} line {ln}: {role} {self.label(j)} holds {val}; "
                                         "expected a number") from None
            raise
        bad = ~np.isfinite(x)
        if bad.any():
            ln = self.lines[int(np.flatnonzero(bad)[0])]
            raise LabRecordError(f"{self.path} line {ln}: {role} {self.label(j)} is not a finite number")
        return x


def _norm_name(s: str) -> str:
    return re.sub(r"\s+", " ", s.strip().strip('"\'')).lower()


def _is_number(s: str, decimal_comma: bool = False) -> bool:
    s = s.strip()
    if not s:
        return False
    if decimal_comma:
        s = s.replace(",", ".")
    try:
        float(s)
    except ValueError:
        return False
    return True


ENCODINGS = ("utf-8", "gbk", "gb18030", "cp1252", "latin-1")   # --encoding: any Python codec name works


# the largest text table and the most rows read (a record of MAX_SAMPLES samples with its preamble)
MAX_TABLE_BYTES = 512 * 2 ** 20
MAX_ROWS = 2 ** 22 + 10000


def _read_bytes(path: str) -> bytes:
    from ..schema import check_input
    if os.path.exists(path) and not os.path.isdir(path):
        check_input(path, error=LabRecordError)    # a FIFO or a device: refused, never opened
    try:
        with open(path, "rb") as fh:     # (a read of MAX_TABLE_BYTES would allocate that much at once)
            data = fh.read(min(os.fstat(fh.fileno()).st_size, MAX_TABLE_BYTES) + 1)
        if len(data) > MAX_TABLE_BYTES:
            raise LabRecordError(f"{path}: a file of more than {MAX_TABLE_BYTES} bytes is not allowed: expected at "
                                 f"most {MAX_TABLE_BYTES} bytes (limit 'table size')")
        return data
    except FileNotFoundError:
        raise LabRecordError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise LabRecordError(f"{path}: is a folder, not a file") from None
    except OSError as e:
        raise LabRecordError(f"{path}: cannot be read ({e.strerror})") from None


_HIGH = re.compile(rb"[\x80-\xff]+")


def _looks_gbk(raw: bytes) -> bool:
    """True when every run of non-ASCII bytes is an even number of bytes in 0x81..0xFE: the shape
    of GBK/GB2312 text (Chinese headers), never that of Windows-1252 text, where an accented
    letter or a degree or micro sign stands alone between ASCII characters."""
    runs = _HIGH.findall(raw)
    return bool(runs) and all(len(r) % 2 == 0 and b"\x80" not in r and b"\xff" not in r for r in runs)


def read_text(path: str, encoding: Optional[str] = None) -> str:
    """A text file's content.  ``encoding`` given: that codec (an error names --encoding).
    Else UTF-8 (with or without BOM); else GBK when the non-ASCII bytes come in GBK pairs
    (Chinese headers); else Windows-1252; else Latin-1 (never fails)."""
    return _decode(path, encoding)[0]


def _decode(path: str, encoding: Optional[str] = None) -> Tuple[str, str]:
    """(text, encoding used) of a file (:func:`read_text`)."""
    raw = _read_bytes(path)
    if raw.startswith(b"\x89HDF"):
        raise LabRecordError(f"{path}: is an HDF5 file, not a text table of gauge signals")
    if encoding:
        try:
            return raw.decode(encoding), encoding
        except LookupError:
            raise LabRecordError(f"--encoding {encoding!r} is not a known text encoding: expected e.g. "
                                 f"{', '.join(ENCODINGS)}") from None
        except UnicodeDecodeError as e:
            raise LabRecordError(f"{path}: byte {e.start} cannot be read as {encoding!r}; give another "
                                 f"--encoding (e.g. {', '.join(ENCODINGS)})") from None
    nlines = raw.count(b"\n")
    if nlines > MAX_ROWS:
        raise LabRecordError(f"{path}: {nlines} lines are not allowed: expected at most {MAX_ROWS} "
                             f"(limit 'rows': the postprocessor reads at most 2^22 samples, SHPB_MAX_SAMPLES)")
    if raw[:2] not in (b"\xff\xfe", b"\xfe\xff") and raw[:3] != b"\xef\xbb\xbf" and b"\x00" in raw[:4096]:
        raise LabRecordError(f"{path}: holds NUL bytes (UTF-16 text without a byte-order mark, or binary data), "
                             f"not allowed: expected text; give --encoding utf-16-le (or utf-16-be)")
    if raw.isascii():
        return raw.decode("ascii"), "ascii"
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):      # UTF-16 with its byte-order mark (Windows "Unicode" text)
        try:
            return raw.decode("utf-16"), "utf-16"
        except UnicodeDecodeError as e:
            raise LabRecordError(f"{path}: starts as UTF-16 text, but byte {e.start} is not UTF-16; give "
                                 f"--encoding") from None
    try:
        return raw.decode("utf-8-sig"), "utf-8"
    except UnicodeDecodeError:
        pass
    for enc in (["gb18030"] if _looks_gbk(raw) else []) + ["cp1252", "latin-1"]:
        try:
            return raw.decode(enc), enc
        except UnicodeDecodeError:
            continue
    raise AssertionError("latin-1 decodes every byte")


_HEAD = 300        # rows split up front in a long text file (head), besides the last 51 (tail)


def _split_rows(texts: List[str], delim: Optional[str]) -> List[List[str]]:
    if delim is None:
        return [ln.split() for ln in texts]
    return list(csv.reader(texts, delimiter=delim, skipinitialspace=True))


def _split(line: str, delim: Optional[str]) -> List[str]:
    if delim is None:
        return line.split()
    return next(csv.reader([line], delimiter=delim, skipinitialspace=True), [])


def _detect_delimiter(sample: List[str]) -> Tuple[Optional[str], bool]:
    """(delimiter, decimal_comma) that splits the sample lines into the most numeric cells with a
    consistent number of fields.  None means runs of blanks."""
    best, best_score = None, -1.0
    for cand in ("\t", ",", ";", "|", None):
        for dec_comma in ((False, True) if cand in ("\t", ";", "|", None) else (False,)):
            rows = [_split(ln, cand) for ln in sample]
            counts = [len(r) for r in rows]
            n = max(set(counts), key=counts.count)
            if n < 2 or counts.count(n) < 0.9 * len(rows):
                continue
            score = sum(_is_number(c, dec_comma) for r in rows for c in r) / len(rows)
            if score > best_score + 1e-9:
                best, best_score = (cand, dec_comma), score
    if best is None or best_score < 2:
        return None, False
    return best


def read_table(path: str, delimiter: Optional[str] = None, sheet: Optional[str] = None,
               encoding: Optional[str] = None) -> Table:
    """Read a table of numbers: an Excel workbook (``.xlsx``/``.xlsm``, read with openpyxl; the
    sheet ``sheet`` = name or 1-based number, default the first) or a delimited text file.

    ``delimiter``: None (detect), a character, or one of the names tab, comma, semicolon, bar,
    space/whitespace.  Blank lines and lines starting with '#' are skipped.  The numeric columns
    are those numeric in every one of the last 50 complete rows; a last row with fewer cells than
    the rows before it (a file cut off while written) is dropped and said so in ``notes``; data
    start at the first row where all numeric columns are numbers; the row just before it is the
    header if it has text in those columns.  Text cells beside the data (key, value, unit — as in
    oscilloscope exports) become ``metadata``."""
    raw_head = _read_bytes(path)[:8]
    if raw_head.startswith(b"PK\x03\x04") or path.lower().endswith((".xlsx", ".xlsm")):
        if delimiter is not None:
            raise LabRecordError(f"--delimiter is for text tables; {path} is an Excel workbook (choose the sheet "
                                 "with --sheet)")
        lines, split, sheet_name, sheets = _xlsx_rows(path, sheet)
        delim, dec_comma, enc, texts, split_char = "xlsx", False, None, None, None
        notes = [f"{path}: sheet {sheet_name!r} of {len(sheets)} ({', '.join(repr(n) for n in sheets)}); choose "
                 "another with --sheet"] if len(sheets) > 1 else []
    else:
        if raw_head.startswith(b"\xd0\xcf\x11\xe0"):
            raise LabRecordError(f"{path}: is a legacy Excel .xls workbook; save it as .xlsx or CSV")
        if sheet is not None:
            raise LabRecordError(f"--sheet {sheet!r} is for Excel workbooks; {path} is a text table")
        text, enc = _decode(path, encoding)
        texts = text.splitlines()
        if re.search(r"(?m)^[ \t\r\f\v]*(#|$)", text.rstrip()):      # blank or comment lines: skip them
            lines = [i + 1 for i, ln in enumerate(texts) if ln.strip() and not ln.lstrip().startswith("#")]
            texts = [texts[i - 1] for i in lines]
        else:
            lines = list(range(1, len(texts) + 1))
        if not lines:
            raise LabRecordError(f"{path}: the file holds no data rows")
        sample = texts[-50:]
        if delimiter is None:
            delim, dec_comma = _detect_delimiter(sample)
            if delim is None and not any(len(ln.split()) >= 2 for ln in sample):
                raise LabRecordError(f"{path}: no columns of numbers found (tried tab, comma, semicolon, bar and "
                                     "blanks as delimiters); give --delimiter")
        else:
            delim = DELIMITERS.get(delimiter, delimiter)
            if delim is not None and (len(delim) != 1 or delim in "\"'"):
                raise LabRecordError(f"--delimiter {delimiter!r} is not allowed: expected one character or one of "
                                     f"{', '.join(DELIMITERS)}")
            dec_comma = delim != "," and any(re.search(r"\d,\d", ln) for ln in sample) and \
                not any(re.search(r"\d\.\d", ln) for ln in sample)
        split_char = delim
        if len(texts) > 4 * _HEAD:     # a long file: split its head and tail now, the data only if needed
            split = _split_rows(texts[:_HEAD], delim) + [None] * (len(texts) - _HEAD - 51) \
                + _split_rows(texts[-51:], delim)
        else:
            split = _split_rows(texts, delim)
        delim = _delim_name(delim)
        notes = []
    # a last row cut short (a file truncated while written) is dropped, never read as data: it
    # would make its columns "not numeric" and the columns could be mistaken for one another
    if len(split) >= 3:
        prev = split[-51:-1]
        width = max(len(r) for r in prev)
        cols = [j for j in range(width) if all(j < len(r) and _is_number(r[j], dec_comma) for r in prev)]
        last = split[-1]
        if cols and not all(j < len(last) and _is_number(last[j], dec_comma) for j in cols):
            have = sum(1 for j in cols if j < len(last) and _is_number(last[j], dec_comma))
            notes.append(f"{path} line {lines[-1]}: the last row has numbers in {have} of the {len(cols)} numeric "
                         "columns (cut off?): dropped")
            split, lines = split[:-1], lines[:-1]
    ncols = max(len(r) for r in split[:_HEAD] + split[-51:] if r is not None)
    tail = split[-50:]
    numeric = [j for j in range(ncols) if all(j < len(r) and _is_number(r[j], dec_comma) for r in tail)]
    if not numeric:
        raise LabRecordError(f"{path}: no column holds numbers in its last rows "
                             f"(delimiter {delim!r}); check the file or give --delimiter")
    first = next((i for i, r in enumerate(split) if r is not None
                  and all(j < len(r) and _is_number(r[j], dec_comma) for j in numeric)), None)
    from ..schema import max_samples
    if first is not None and len(split) - first > max_samples():   # summary would refuse it after the import
        raise LabRecordError(f"{path}: {len(split) - first} data rows are not allowed: expected at most "
                             f"{max_samples()} (limit 'rows': the samples the postprocessor reads, SHPB_MAX_SAMPLES)")
    if None in split[:(first or 0) + 51]:            # the data start late: split everything after all
        split = _split_rows(texts[:len(split)], split_char)
        first = next(i for i, r in enumerate(split)
                     if all(j < len(r) and _is_number(r[j], dec_comma) for j in numeric))
    names = None
    if first > 0:
        h = split[first - 1]
        if all(j < len(h) and str(h[j]).strip() and not _is_number(h[j], dec_comma) for j in numeric):
            names = [str(c).strip() for c in h] + [""] * (ncols - len(h))
    # HopPyBar's .raw: waveform columns whose first two rows are t0 and the sample interval (the
    # same value in every waveform column, the second positive): header rows, not samples
    time_base = None
    if names and first + 2 < len(split) and all(re.search(r"waveform", names[j], re.I) for j in numeric) \
            and split[first + 1] is not None and all(j < len(split[first + 1])
                                                     and _is_number(split[first + 1][j], dec_comma) for j in numeric):
        r0, r1 = split[first], split[first + 1]
        v0 = [float(r0[j].replace(",", ".") if dec_comma else r0[j]) for j in numeric]
        v1 = [float(r1[j].replace(",", ".") if dec_comma else r1[j]) for j in numeric]
        if len(set(v0)) == 1 and len(set(v1)) == 1 and v1[0] > 0 and np.isfinite(v0[0]) and np.isfinite(v1[0]):
            time_base = (v0[0], v1[0])
            notes.append(f"{path} lines {lines[first]}-{lines[first + 1]}: t0 = {v0[0]:.6g} and dt = {v1[0]:.6g} "
                         "(HopPyBar .raw header rows, not samples): time = t0 + i dt")
    meta: Dict[str, str] = {}
    pre = first - (1 if names else 0)
    for i, r in enumerate(split):
        if i >= pre and i >= first + 50:
            break  # text beside the data sits in the first rows
        cells = [str(c).strip() for j, c in enumerate(r) if (i < pre or j not in numeric)]
        cells = [c for c in cells if c]
        if len(cells) >= 2 and not _is_number(cells[0]) and len(meta) < 100:
            meta[cells[0]] = " ".join(cells[1:])
    lazy = None in split
    if time_base is not None:
        first += 2
    return Table(path=path, rows=None if lazy else split[first:], lines=lines[first:], ncols=ncols, names=names,
                 text_rows=texts[first:len(split)] if delim != "xlsx" else None,
                 split_char=None if delim in ("xlsx", "whitespace") else split_char,
                 numeric=numeric, delimiter=delim, decimal_comma=dec_comma, metadata=meta, notes=notes,
                 encoding=enc, time_base=time_base)


def is_hoppybar_raw(path: str) -> bool:
    """True for a HopPyBar .raw file: tab separated, the first line's third and fourth cells name
    the waveforms (``Incident/Reflected Waveform``, ``Transmitted Waveform``), the test's metadata
    in columns 1-2.  A path that is not a regular file (a FIFO, a device) is none: never opened here
    (the reader refuses it in one line)."""
    import os
    import stat
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return False
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    line = head.split(b"\n", 1)[0].decode("latin-1").rstrip("\r")
    cells = line.split("\t")
    return len(cells) >= 4 and all(re.search(r"waveform", c, re.I) for c in cells[2:4])


# Bounds of an .xlsx workbook, checked before and while it is read (the memory a workbook takes is
# that of its cells: the same bound as a text table's rows, MAX_ROWS, with a few columns each)
XLSX_MAX_MEMBERS = 10000                 # parts in the zip archive
XLSX_MAX_PART_BYTES = 1024 * 2 ** 20     # uncompressed size of one part (the sheet's XML)
XLSX_MAX_SHARED_BYTES = 64 * 2 ** 20     # uncompressed size of xl/sharedStrings.xml (read whole by openpyxl)
XLSX_MAX_TOTAL_BYTES = 2048 * 2 ** 20    # uncompressed size of all parts
XLSX_MAX_COLUMNS = 256                   # a cell beyond column IV is refused
XLSX_MAX_CELLS = 2 ** 25                 # non-empty cells of the sheet
XLSX_PROLOG = 65536                      # a part's root element must start within its first 64 KiB


def _xlsx_limit(path: str, what: str, value, limit, unit: str = "") -> LabRecordError:
    return LabRecordError(f"{path}: {what} {value}{unit} is not allowed: expected at most {limit}{unit} "
                          f"(limit {what!r} of an .xlsx workbook)")


def _xlsx_archive(path: str):
    """The workbook's zip archive, its parts checked against the bounds above and for DTDs (an
    .xlsx has none: a <!DOCTYPE> or <!ENTITY> is an XML entity attack, refused before any parser
    sees it)."""
    import zipfile
    try:
        z = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError) as e:
        raise LabRecordError(f"{path}: is not a readable .xlsx workbook ({type(e).__name__}: "
                             f"{' '.join(str(e).split())[:200]})") from None
    try:
        infos = z.infolist()
        if len(infos) > XLSX_MAX_MEMBERS:
            raise _xlsx_limit(path, "parts in the archive", len(infos), XLSX_MAX_MEMBERS)
        total = 0
        for i in infos:
            shared = i.filename.lower().endswith("sharedstrings.xml")
            lim, what = (XLSX_MAX_SHARED_BYTES, "shared strings size") if shared else \
                (XLSX_MAX_PART_BYTES, "part size")
            if i.file_size > lim:
                raise LabRecordError(f"{path}: part {i.filename} unpacks to {i.file_size} bytes, not allowed: expected "
                                     f"at most {lim} bytes (limit {what!r} of an .xlsx workbook)")
            total += i.file_size
        if total > XLSX_MAX_TOTAL_BYTES:
            raise _xlsx_limit(path, "unpacked size", total, XLSX_MAX_TOTAL_BYTES, " bytes")
        for i in infos:
            if not i.filename.lower().endswith((".xml", ".rels", ".vml")) or i.file_size == 0:
                continue
            try:
                with z.open(i) as fh:
                    head = fh.read(XLSX_PROLOG)
            except Exception as e:  # noqa: BLE001 - a damaged part: zlib.error, BadZipFile, CRC ...
                raise LabRecordError(f"{path}: part {i.filename[:100]} cannot be read ({type(e).__name__}: "
                                     f"{' '.join(str(e).split())[:200]})") from None
            if head[:2] in (b"\xff\xfe", b"\xfe\xff") or b"\x00" in head[:4]:
                text = head.decode("utf-16", errors="ignore")
            else:
                text = head.decode("latin-1")
            if re.search(r"<!\s*(DOCTYPE|ENTITY)", text, re.I):
                raise LabRecordError(f"{path}: part {i.filename} declares a DTD (<!DOCTYPE> or <!ENTITY>), not allowed: "
                                     f"expected plain .xlsx XML (entity declarations are refused, never expanded)")
            if not re.search(r"<(?![?!])", text) and len(head) == XLSX_PROLOG:
                raise LabRecordError(f"{path}: part {i.filename} has no XML element in its first {XLSX_PROLOG} bytes, "
                                     f"not allowed: expected plain .xlsx XML")
    except BaseException:
        z.close()
        raise
    return z


_COL = re.compile(r"([A-Za-z]{1,3})")


def _sheet_cells(path: str, src, shared: List[str], date_styles=(), epoch=None):
    """(row number, cells as strings) of every row of a sheet's XML, streamed: each cell is dropped
    from the tree as soon as it is read, so the memory is that of the cells kept (bounded by
    XLSX_MAX_CELLS) whatever the sheet's claimed dimension, empty rows or row attributes."""
    import xml.etree.ElementTree as ET
    row_el, row_no, cells, ncells, col = None, 0, {}, 0, 0
    for ev, el in ET.iterparse(src, events=("start", "end")):
        tag = el.tag.rsplit("}", 1)[-1]
        if ev == "start":
            if tag == "row":
                row_el, cells, col = el, {}, 0
                r = el.get("r")
                try:
                    row_no = int(r) if r is not None else row_no + 1
                except ValueError:
                    raise LabRecordError(f"{path}: a row number {r[:20]!r} is not allowed: expected a whole "
                                         f"number") from None
                if not 1 <= row_no <= MAX_ROWS:
                    raise _xlsx_limit(path, "row number", row_no, MAX_ROWS)
            continue
        if tag == "c" and row_el is not None:
            ref = el.get("r")
            m = _COL.match(ref) if ref else None
            if m:
                col = 0
                for ch in m.group(1).upper():
                    col = col * 26 + ord(ch) - 64
            else:
                col += 1
            if col > XLSX_MAX_COLUMNS:
                raise _xlsx_limit(path, "column", col, XLSX_MAX_COLUMNS)
            t = el.get("t", "n")
            v = None
            for ch in el:
                name = ch.tag.rsplit("}", 1)[-1]
                if name == "v":
                    v = ch.text
                elif name == "is":
                    v = "".join(x.text or "" for x in ch.iter() if x.tag.rsplit("}", 1)[-1] == "t")
            if v is None or v == "":
                text = ""
            elif t == "s":
                try:
                    text = str(shared[int(v)])
                except (ValueError, IndexError):
                    raise LabRecordError(f"{path}: row {row_no}: shared string {v[:20]!r} does not exist") from None
            elif t in ("n", ""):
                try:     # as openpyxl reads a number: an int unless it has a '.' or an exponent
                    num = float(v if any(c in v for c in ".eE") else int(v))
                    text = repr(num)
                    style = el.get("s")
                    if style is not None and style.isdigit() and int(style) in date_styles:
                        from openpyxl.utils.datetime import from_excel
                        text = str(from_excel(num, epoch) if epoch is not None else from_excel(num))
                except (ValueError, OverflowError, TypeError):
                    text = v
            elif t == "b":
                text = "True" if v.strip() in ("1", "true") else "False"
            else:
                text = v
            if text != "":
                cells[col] = text
                ncells += 1
                if ncells > XLSX_MAX_CELLS:
                    raise _xlsx_limit(path, "cells", ncells, XLSX_MAX_CELLS)
            row_el.remove(el)
        elif tag == "row":
            if cells:
                width = max(cells)
                yield row_no, [cells.get(j, "") for j in range(1, width + 1)]
            el.clear()
            row_el = None
        elif tag == "sheetData":
            el.clear()


def _xlsx_rows(path: str, sheet: Optional[str]):
    """(row numbers, rows of cell strings, sheet name, all sheet names) of one worksheet.  The
    workbook is checked first (:func:`_xlsx_archive`: part sizes, DTDs) and its sheet read as a
    stream (:func:`_sheet_cells`: rows, columns and cells bounded, the limit hit named)."""
    try:
        import openpyxl
    except ImportError:
        raise LabRecordError(f"{path}: reading Excel workbooks needs openpyxl (Debian: python3-openpyxl; "
                             "tools/install-deps.sh installs it), or save the sheet as CSV") from None
    _xlsx_archive(path).close()
    try:
        wb = openpyxl.load_workbook(path, read_only=True, data_only=True)
    except Exception as e:    # zipfile.BadZipFile, KeyError, InvalidFileException, XML errors ...
        raise LabRecordError(f"{path}: is not a readable .xlsx workbook ({type(e).__name__}: "
                             f"{' '.join(str(e).split())[:200]})") from None
    try:
        names = list(wb.sheetnames)
        if not names:
            raise LabRecordError(f"{path}: the workbook has no sheets")
        if sheet is None:
            name = names[0]
        elif re.fullmatch(r"\d+", str(sheet).strip()):
            k = int(sheet)
            if not 1 <= k <= len(names):
                raise LabRecordError(f"{path}: --sheet {k} does not exist: the workbook has sheets 1..{len(names)} "
                                     f"({', '.join(repr(n) for n in names)})")
            name = names[k - 1]
        elif sheet in names:
            name = sheet
        else:
            raise LabRecordError(f"{path}: no sheet named {sheet!r}; the sheets are "
                                 f"{', '.join(repr(n) for n in names)}")
        lines, rows = [], []
        ws = wb[name]
        try:
            with ws._get_source() as src:
                for i, cells in _sheet_cells(path, src, list(getattr(ws, "_shared_strings", None) or []),
                                             set(getattr(wb, "_date_formats", None) or ()),
                                             getattr(wb, "epoch", None)):
                    if cells and not cells[0].lstrip().startswith("#"):
                        lines.append(i)
                        rows.append(cells)
        except LabRecordError:
            raise
        except Exception as e:  # noqa: BLE001 - ParseError, zlib.error, BadZipFile, KeyError ...
            raise LabRecordError(f"{path}: sheet {name!r} cannot be read ({type(e).__name__}: "
                                 f"{' '.join(str(e).split())[:200]})") from None
    finally:
        wb.close()
    if not rows:
        raise LabRecordError(f"{path}: sheet {name!r} holds no data rows")
    return lines, rows, name, names


def _delim_name(d: Optional[str]) -> str:
    return {None: "whitespace", "\t": "tab"}.get(d, d)
