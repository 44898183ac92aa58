"""yade-batch parameter tables, read without YADE (for validation, sweeps and the LIGGGHTS driver).

The format is YADE's (utils.TableParamReader): '#' starts a comment; the first non-blank line holds
the column names; each further non-blank line is one job, identified by its line number in the
file (as an editor shows it, 1-based); values are Python literals (strings quoted); '*' means
"the default"; a 'description' column names the job (synthesised from the values if absent);
columns starting with '!' are environment variables for the job, not parameters (read here into
``Job.env``; ``./shpb sweep`` refuses them, since it runs every row in the kit's own environment:
docs/sweep.md).  A table must be UTF-8 text with a header and at least one row.
"""
from __future__ import annotations

import ast
import shlex
from dataclasses import dataclass, field
from typing import Dict, List

from .errors import ParameterError
from .params import Params, parse_params

ENGINE_COLUMNS = ("out", "progress")
MAX_TABLE_BYTES = 16 * 2 ** 20


@dataclass(frozen=True)
class Job:
    line: int                 # 1-based line number in the table file
    description: str
    values: Dict[str, object]  # model parameters given by the row (defaults omitted)
    params: Params
    env: Dict[str, str]
    knobs: Dict[str, object] = field(default_factory=dict)   # the engine columns' values (out, progress)


def _split(line: str) -> List[str]:
    lex = shlex.shlex(line, posix=False)
    lex.whitespace_split = True
    lex.commenters = "#"
    return list(lex)


def read_table(path: str) -> List[Job]:
    """Parse and validate a whole table; a bad column or value raises ParameterError naming the
    file, the line, the column and the value (nothing is run before every row is valid)."""
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_TABLE_BYTES + 1)
    except OSError as e:
        raise ParameterError(path, "(unreadable)", f"a readable table file ({e.strerror})") from None
    if len(data) > MAX_TABLE_BYTES:
        raise ParameterError(path, f"(more than {MAX_TABLE_BYTES} bytes)", "a parameter table of at most "
                             f"{MAX_TABLE_BYTES} bytes")
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise ParameterError(path, "(UTF-16 text)", "a UTF-8 text file (save the table as UTF-8): a header line of "
                             "column names, then one row per run")
    if data.startswith(b"\xef\xbb\xbf"):      # a UTF-8 byte-order mark (Windows editors): not part of the header
        data = data[3:]
    if b"\0" in data:
        raise ParameterError(path, "(binary data)", "a text file: a header line of column names, then one row "
                             "per run")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ParameterError(path, f"(byte {e.start}: not UTF-8)", "a UTF-8 text file: a header line of column "
                             "names, then one row per run") from None
    lines = text.splitlines()
    header, jobs = None, []
    for no, raw in enumerate(lines, start=1):
        try:
            toks = _split(raw)
        except ValueError as e:        # shlex: an unclosed quote
            raise ParameterError(f"{path}:{no}", raw.strip(), f"values separated by blanks, quotes closed ({e})") \
                from None
        if not toks:
            continue
        if header is None:
            header = toks
            dup = {h for h in header if header.count(h) > 1}
            if dup:
                raise ParameterError(f"{path}: column", sorted(dup)[0], "each column once")
            continue
        if len(toks) != len(header):
            raise ParameterError(f"{path}:{no}", raw.strip(), f"{len(header)} values (columns: {' '.join(header)})")
        values, env, knobs, desc = {}, {}, {}, None
        for col, tok in zip(header, toks):
            if col == "description":
                # YADE takes the description as raw text (it is not eval()ed); accept a quoted one too
                desc = tok[1:-1] if len(tok) >= 2 and tok[0] == tok[-1] and tok[0] in "'\"" else tok
                continue
            if col.startswith("!"):
                env[col[1:]] = str(_literal(tok, path, no, col))
                continue
            if col in ENGINE_COLUMNS:
                knobs[col] = _literal(tok, path, no, col)
                continue
            if tok == "*":
                continue
            values[col] = _literal(tok, path, no, col)
        try:
            params = parse_params(values)
        except ParameterError as e:
            raise ParameterError(f"{path}:{no} column '{e.field}'", e.value, e.allowed) from None
        if desc is None:
            desc = ",".join(f"{k}={v}" for k, v in values.items()) or f"line{no}"
        jobs.append(Job(no, str(desc), values, params, env, knobs))
    if header is None:
        raise ParameterError(path, "(empty)", "a header line with column names and at least one row")
    if not jobs:
        raise ParameterError(path, "(a header line and no row)", "a header line with column names and at "
                             "least one row")
    return jobs


def _literal(tok: str, path: str, no: int, col: str):
    try:
        return ast.literal_eval(tok)
    except (ValueError, SyntaxError):
        # yade-batch eval()s the value; a bare word is most likely an unquoted string
        raise ParameterError(f"{path}:{no} column '{col}'", tok,
                             "a Python literal (quote strings: 'lattice')") from None
