"""The engine of ``threep validate``: check a whole raw dataset against the data contract.

:func:`validate_dataset` returns every problem it finds (it never stops at the first and
never raises for bad data); each :class:`Problem` names the file (relative to the dataset
folder), the location (spreadsheet row/column or YAML key) and what was expected.
See docs/data-format.md for the contract itself.
"""

from __future__ import annotations

import difflib
import gc
import io
import json
import math
import os
import re
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cache, lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from threep_analysis.io._table import (
    MAX_COLUMNS,
    MAX_HEADER_BYTES,
    Issue,
    decimal_mark,
    not_regular,
    parse_number,
    point_decimal,
    read_dialect,
    read_text,
)
from threep_analysis.io.dlt import reconstruct, scan_coefs
from threep_analysis.io.dltdv import scan_xypts, scan_xyzpts, scan_xyzres
from threep_analysis.io.errors import cap_message
from threep_analysis.io.forces import scan_force
from threep_analysis.io.offsets import scan_offsets, tracked_cameras
from threep_analysis.io.paths import (
    PathCache,
    dataset_file,
    resolve_in,
    resolve_sibling,
    same_file_key,
)
from threep_analysis.io.profile import CameraProfile, distortion_trend, scan_profile, undistort_px
from threep_analysis.io.schema_walk import coerce_integers, key_path, non_finite, unknown_keys
from threep_analysis.io.units import (
    MM_PER_UNIT,
    TYPICAL_CLAW_DISTANCE_BL,
    TYPICAL_SLIDING_FRICTION,
    TYPICAL_STROKE_RATIO,
    length_unit,
    points_to_mm,
    scale_mismatch,
    slide_deceleration_mm_s2,
    stroke_mm,
    unit_mismatch,
)
from threep_analysis.units import G_MM_S2, UM_TO_MM

# --- the contract in code ---------------------------------------------------------------

EXPERIMENTS = ("locomotion", "claw_drag", "claw_self_pull", "stopping",
               "transmission_bench", "transmission_sweep")
SETUPS = ("tunnel", "free", "bench", "stage")
ALLOWED_SETUPS: dict[str, tuple[str, ...]] = {
    "locomotion": ("tunnel", "free"),
    "stopping": ("tunnel", "free", "stage"),
    "transmission_bench": ("bench",),
    "transmission_sweep": ("bench",),
    "claw_drag": ("stage",),
    "claw_self_pull": ("stage", "bench"),
}
DRIVEN = frozenset({"locomotion", "claw_self_pull", "transmission_bench", "transmission_sweep"})
"""Experiments where the robot is driven: ``frequency_hz`` > 0 and ``amplitude`` required."""
TRACKED = ("locomotion", "stopping", "transmission_bench", "transmission_sweep")
BENCH = frozenset({"transmission_bench", "transmission_sweep"})
FORCE = frozenset({"claw_drag", "claw_self_pull"})
FILE_KINDS: dict[str, tuple[str, ...]] = {
    "locomotion": ("xypts", "xyzpts"),
    "stopping": ("xypts", "xyzpts"),
    "transmission_bench": ("xypts", "xyzpts"),
    "transmission_sweep": ("xypts", "xyzpts"),
    "claw_drag": ("force",),
    "claw_self_pull": ("force",),
}
ROLES: dict[str, tuple[str, ...]] = {
    "locomotion": ("body", "claw_front", "claw_rear"),
    "stopping": ("body",),
    "transmission_bench": ("input", "output"),
    "transmission_sweep": ("output_front", "output_rear"),
}
OPTIONAL_ROLES: dict[str, tuple[str, ...]] = {"locomotion": ("claw_front", "claw_rear")}
"""Roles a point map may leave out, together: locomotion without claw tracks (tracking the
claws needs ~20 frames per drive cycle) gets body speeds only; the claw-state fit, Fig. 9,
the model overlay and the gap diagnosis are then not planned (io.plan)."""
ANY_OF_ROLES: dict[str, tuple[str, ...]] = {"transmission_sweep": ("output_front", "output_rear")}
"""Roles of which a point map needs at least one: a sweep may track one output (its
amplitude is then that output's; with both, their mean per trial)."""
REQUIRED_COLUMNS = ("trial", "experiment", "setup", "frequency_hz", "amplitude", "rate_hz",
                    "file")
OPTIONAL_COLUMNS = ("calibration", "notes")
EXTRA_COLUMN_PATTERN = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
"""Name an extra trials.csv column (operator, date, surface, ...) must match to be kept."""


def extra_columns(columns: Sequence[str]) -> list[str]:
    """The extra trials.csv columns among ``columns``, in order: neither required nor
    optional, a plain name (:data:`EXTRA_COLUMN_PATTERN`) and not close to a known column
    (``frequency`` or ``rate`` stay errors with a did-you-mean hint: a misspelt column
    must not pass as an extra one). Extra columns are kept as text and carried into the
    per-trial results (docs/data-format.md, trials.csv)."""
    known = REQUIRED_COLUMNS + OPTIONAL_COLUMNS
    return [c for c in columns if c not in known and EXTRA_COLUMN_PATTERN.match(str(c))
            and not _suggest(str(c), known)]


MIN_SAMPLES_PER_CYCLE = 4.0
"""``rate_hz`` must be at least this many times ``frequency_hz`` to resolve a drive cycle."""
MAX_MEDIAN_RES_PX = 10.0
"""A 2-D trial whose median DLT residual exceeds this does not match its calibration."""
TRIAL_ID = re.compile(r"^[A-Za-z0-9_-]+$")
"""Characters of a trial id: ids become file names (viewer recordings, per-trial
outputs) and command-line arguments."""
MAX_TRIAL_ID_CHARS = 64
"""Longest trial id (a file name may have 255 bytes; ids get prefixes and suffixes)."""
MIN_FORCE_PEAK_MN = 0.1
"""A claw force trace whose largest |force| is below this is not in mN (newtons?)."""
STAGE_SPEED_TOLERANCE = 0.5
"""Allowed relative deviation of the stage_mm slope from ``instruments.stage.speed_mm_s``."""


ERROR = "error"
WARNING = "warning"
"""Problem severities: an error makes the dataset invalid (validate exits 1, the workflow
stops); a warning is printed in the report and the run log but the data are used."""

REPORT_MAX_ALIKE = 5
"""format_report shows this many problems of one kind (same file, same message apart
from quoted values and numbers), then "... and N more like this"."""


@dataclass(frozen=True)
class Problem:
    """One problem in a dataset: file (relative to the dataset folder), location, message,
    ``level`` (:data:`ERROR` or :data:`WARNING`). Quoted values and over-long texts are
    cut when the Problem is made (``io.errors.cap_message``), so no report echoes a
    100 KB value."""

    file: str
    location: str
    message: str
    level: str = ERROR

    def __post_init__(self) -> None:  # every quoted user value bounded, in one place
        for name in ("file", "location", "message"):
            object.__setattr__(self, name, cap_message(getattr(self, name)))

    def __str__(self) -> str:
        head = ", ".join(x for x in (self.file, self.location) if x)
        text = f"{head}: {self.message}" if head else self.message
        return f"warning: {text}" if self.level == WARNING else text


def errors_of(problems: list[Problem]) -> list[Problem]:
    """The problems that refuse the dataset (warnings dropped)."""
    return [p for p in problems if p.level != WARNING]


_ALIKE = re.compile(r"'[^']*'|\"[^\"]*\"|[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")


def _kind_of(p: Problem) -> tuple[str, str, str]:
    """Problems "like" each other: same file, level and message once quoted values and
    numbers are blanked (``file 'a' not found`` ~ ``file 'b' not found``)."""
    return p.file, p.level, _ALIKE.sub("#", p.message)


def format_report(problems: list[Problem], path: str | os.PathLike) -> str:
    """Human-readable report: a summary line, then the problems grouped by kind (see
    :func:`_kind_of`), each kind in the order it was first found; of a kind with more than
    :data:`REPORT_MAX_ALIKE` problems, the first ones and then ``... and N more like this``
    (so a table with 10^5 identical mistakes gives a short report)."""
    errs = errors_of(problems)
    n_warn = len(problems) - len(errs)
    warn = f", {n_warn} warning{'s' if n_warn != 1 else ''}" if n_warn else ""
    if not errs:
        head = f"{path}: dataset is valid (no problems found{warn})"
        if not problems:
            return head + "\n"
    else:
        n = len(errs)
        head = f"{path}: {n} problem{'s' if n != 1 else ''} found{warn}"
    groups: dict[tuple[str, str, str], list[Problem]] = {}
    with _gc_paused():
        for p in problems:
            groups.setdefault(_kind_of(p), []).append(p)
    lines = [head]
    for members in groups.values():
        lines += [f"  {p}" for p in members[:REPORT_MAX_ALIKE]]
        if len(members) > REPORT_MAX_ALIKE:
            lines.append(f"  ... and {len(members) - REPORT_MAX_ALIKE} more like this in "
                         f"{members[0].file or 'the dataset'}")
    return "\n".join(lines) + "\n"


# --- YAML --------------------------------------------------------------------------------

_FLOAT_RE = re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+][0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.X)


class _Loader(yaml.SafeLoader):
    """Safe loader that records duplicate keys and reads ``5e-3`` as a float."""

    def __init__(self, stream: Any) -> None:
        super().__init__(stream)
        self.duplicates: list[tuple[str, int]] = []


def _construct_mapping(loader: _Loader, node: yaml.MappingNode, deep: bool = False) -> dict:
    loader.flatten_mapping(node)
    seen: set = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            if key in seen:
                loader.duplicates.append((str(key), key_node.start_mark.line + 1))
            seen.add(key)
        except TypeError:  # unhashable key: let the constructor report it
            pass
    return yaml.constructor.SafeConstructor.construct_mapping(loader, node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_RE, list("-+0123456789."))


YAML_MAX_BYTES = 1_000_000
"""Largest dataset YAML read (a dataset.yaml is about 1 kB)."""
YAML_MAX_DEPTH = 20
"""Deepest nesting of mappings/lists, aliases expanded (dataset.yaml needs 4)."""
YAML_MAX_NODES = 100_000
"""Most values (scalars, mappings, lists) once every alias is expanded: bounds the memory
an alias bomb (``a2: [*a1, *a1, ...]``, nine levels of nine) could make the loader and the
schema check use."""


class YamlLimitIssue(Issue):
    """An Issue raised because a YAML file exceeds a size, depth or alias limit."""


def _yaml_limit(loader: _Loader, name: str) -> Issue | None:
    """Walk the parser's events (no objects are built and nothing recurses) and return
    the first limit the document exceeds, with its line, or None."""
    stack: list[list] = []  # open collections: [expanded nodes, depth below, anchor]
    anchors: dict[str, tuple[int, int]] = {}  # anchor -> (expanded nodes, depth)
    total = 0
    while loader.check_event():
        ev = loader.get_event()
        line = f"line {ev.start_mark.line + 1}" if ev.start_mark else ""
        if isinstance(ev, yaml.CollectionStartEvent):
            stack.append([1, 0, ev.anchor])
            size, depth = 1, 0
            total += 1
        elif isinstance(ev, yaml.CollectionEndEvent):
            n, below, anchor = stack.pop()
            if anchor:
                anchors[anchor] = (n, below + 1)
            if stack:
                stack[-1][0] += n
                stack[-1][1] = max(stack[-1][1], below + 1)
            continue
        elif isinstance(ev, yaml.ScalarEvent | yaml.AliasEvent):
            if isinstance(ev, yaml.AliasEvent):
                if any(open_[2] == ev.anchor for open_ in stack):
                    return YamlLimitIssue(line, f"alias *{ev.anchor} refers to a collection "
                                          "that contains it (a recursive structure); write "
                                          "the values out")
                size, depth = anchors.get(ev.anchor, (1, 0))
            else:
                size, depth = 1, 0
                if ev.anchor:
                    anchors[ev.anchor] = (1, 0)
            total += size
            if stack:
                stack[-1][0] += size
                stack[-1][1] = max(stack[-1][1], depth)
        else:
            continue
        if len(stack) + depth > YAML_MAX_DEPTH:
            return YamlLimitIssue(line, f"nested more than {YAML_MAX_DEPTH} levels deep "
                                  f"(the limit for {name}, which needs about 4); flatten it "
                                  "or check that this is the right file")
        if total > YAML_MAX_NODES:
            return YamlLimitIssue(line, f"more than {YAML_MAX_NODES} values once YAML aliases "
                                  f"(*name) are expanded (the limit for {name}); write the "
                                  "values out instead of nesting aliases")
    return None


def load_yaml(path: str | os.PathLike) -> tuple[Any, list[Issue]]:
    """Safe-load a YAML file; return ``(data or None, issues)`` with line numbers.

    Bounded: a file over :data:`YAML_MAX_BYTES`, nested deeper than
    :data:`YAML_MAX_DEPTH` or expanding (through aliases) to more than
    :data:`YAML_MAX_NODES` values is refused with one :class:`YamlLimitIssue` before any
    object is built."""
    p = Path(path)
    name = p.name
    if (nr := not_regular(p)) is not None:  # a FIFO would block the read
        return None, [Issue("", f"{name} {nr}; expected a text file")]
    try:
        with open(p, "rb") as fh:
            raw = fh.read(YAML_MAX_BYTES + 1)
        if len(raw) > YAML_MAX_BYTES:
            return None, [YamlLimitIssue("", f"file is larger than {YAML_MAX_BYTES} bytes (the "
                                         f"limit for {name}, which is about 1 kB); check "
                                         "that this is the right file")]
        text = raw.decode("utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        return None, [Issue("", f"cannot read file ({exc})")]
    loader = _Loader(text)
    try:
        limit = _yaml_limit(loader, name)
        if limit is not None:
            return None, [limit]
        loader.dispose()
        loader = _Loader(text)
        data = loader.get_single_data()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        what = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        ctx = getattr(exc, "context", None)
        return None, [Issue(where, f"YAML syntax error: {what}" + (f" ({ctx})" if ctx else ""))]
    finally:
        loader.dispose()
    issues = [Issue(f"line {line}", f"duplicate key {key!r} (YAML keeps only the last one)")
              for key, line in loader.duplicates]
    return data, issues


@cache
def dataset_schema() -> dict:
    """The JSON Schema (draft 2020-12) of ``dataset.yaml``."""
    text = resources.files("threep_analysis.io").joinpath(
        "schemas/dataset.schema.json").read_text(encoding="utf-8")
    return json.loads(text)


def _schema_problems(meta: Any) -> list[Problem]:
    """Schema errors of dataset.yaml, plus every non-finite number and unknown key (with
    a did-you-mean hint); integral floats at integer places are made ints first."""
    import jsonschema

    schema = dataset_schema()
    coerce_integers(meta, schema)
    out = [Problem("dataset.yaml", f"key {key}", f"must be a finite number, got {v!r}; "
                   "write the measured value (see docs/data-format.md for the range)")
           for key, v in non_finite(meta)]
    for where, key, allowed, hint in unknown_keys(meta, schema):
        full = f"{where}.{key}" if where else key
        out.append(Problem("dataset.yaml", f"key {full}", f"unknown key {key!r} (allowed "
                           f"{'in ' + where if where else 'at the top level'}: "
                           f"{', '.join(allowed)}){hint}"))
    validator = jsonschema.Draft202012Validator(schema)
    errors = sorted(validator.iter_errors(meta), key=lambda e: [str(x) for x in e.absolute_path])
    for e in errors:
        key = key_path(tuple(e.absolute_path))
        v = e.validator
        if v == "additionalProperties" or (isinstance(e.instance, float)
                                           and not np.isfinite(e.instance)):
            continue  # reported above, with a hint
        if v == "required":
            m = re.match(r"^'(.+)' is a required property", e.message)
            missing = m.group(1) if m else e.message
            key = f"{key}.{missing}" if key else missing
            msg = "missing required key"
            if key.startswith("units"):
                msg += " (units must be length: m, cm or mm, time: s, force: mN, mass: mg)"
        elif v == "const":
            msg = f"must be {e.validator_value!r}, got {e.instance!r}"
            if key.startswith("units"):
                msg += " (the pipeline only accepts lengths in m, cm or mm, and s, mN, mg; convert the data)"
        elif v == "type":
            msg = f"must be of type {e.validator_value}, got {e.instance!r}"
            if e.validator_value == "integer" and isinstance(e.instance, float):
                msg += " (a whole number)"
        elif v == "enum":
            msg = f"must be one of {', '.join(map(repr, e.validator_value))}, got {e.instance!r}"
            if key == "units.length":
                msg += " (the unit of the tracks' 3-D coordinates and of the calibration)"
        elif v in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"):
            msg = f"{e.instance!r} is outside the physical range {_range_text(e.schema)}" \
                  " (docs/data-format.md); check the value and its unit"
        else:
            msg = e.message
        out.append(Problem("dataset.yaml", f"key {key}" if key else "top level", msg))
    return out


def _range_text(schema: dict) -> str:
    lo = schema.get("minimum", schema.get("exclusiveMinimum"))
    hi = schema.get("maximum", schema.get("exclusiveMaximum"))
    left = "[" if "minimum" in schema else "("
    right = "]" if "maximum" in schema else ")"
    return f"{left}{lo:g}, {hi:g}{right}" if lo is not None and hi is not None else \
        (f">= {lo:g}" if lo is not None else f"<= {hi:g}")


# --- robot mass against its size ------------------------------------------------------------

DENSEST_MG_MM3 = 22.6
"""Density of osmium, the densest material (22.6 g/cm^3 = mg/mm^3): no robot of body
length L weighs more than an osmium cube of side L."""
LIGHTEST_BODY_MG_MM3 = 1e-4
"""Least mass per L^3 of a body of length L: at least L x L/10 x L/100 of a solid at least
as dense as balsa (0.1 g/cm^3), i.e. 0.1 mg/mm^3 x L^3 / 1000."""
TYPICAL_BULK_DENSITY_MG_MM3 = 0.05
"""Typical mass per L^3 of a small legged or crawling robot (laminate, wires, actuator in
a body far thinner than long): the geometric middle of ~0.016 (a 1.4 g, 45 mm legged
microrobot) and ~0.14 (a 0.58 g, 16 mm crawler); accepted with the factor sqrt(10) of
``io.units.PLAUSIBLE_FACTOR`` either side (0.016-0.16), so a factor-10 mistake leaves
the window. Outside it is a warning only: robots of other builds exist."""


def mass_problems(meta: Any) -> list[Problem]:
    """``robot.mass_mg`` against ``robot.body_length_mm``: an error when the mean density
    over the body's L^3 cube is outside what matter allows (:data:`DENSEST_MG_MM3`,
    :data:`LIGHTEST_BODY_MG_MM3`), a warning when it is outside the typical window
    (:data:`TYPICAL_BULK_DENSITY_MG_MM3` x/÷ sqrt(10)); both name the unit the number
    looks like (grams, micrograms) when that brings it inside."""
    from threep_analysis.io.units import PLAUSIBLE_FACTOR

    m, length = _get(meta, "robot", "mass_mg"), _get(meta, "robot", "body_length_mm")
    if not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
               and v > 0 for v in (m, length)):
        return []  # missing or not a number: the schema check says so
    robot = dataset_schema()["properties"]["robot"]["properties"]
    if m < robot["mass_mg"]["minimum"] or length < robot["body_length_mm"]["minimum"]:
        return []  # below the schema's physical lower bound: reported there
    cube = float(length) ** 3
    rho = float(m) / cube
    lo, hi = TYPICAL_BULK_DENSITY_MG_MM3 / PLAUSIBLE_FACTOR, \
        TYPICAL_BULK_DENSITY_MG_MM3 * PLAUSIBLE_FACTOR
    if LIGHTEST_BODY_MG_MM3 <= rho <= DENSEST_MG_MM3 and lo <= rho <= hi:
        return []
    hints = [f"the mass looks like {unit} (write {m * factor:.4g} mg)"
             for factor, unit in ((1000.0, "grams"), (1e-3, "micrograms"))
             if lo <= rho * factor <= hi]
    hints += [f"robot.body_length_mm looks like {unit} (write {length * factor:.4g} mm)"
              for factor, unit in ((10.0, "centimetres"), (1000.0, "metres"))
              if lo <= rho / factor**3 <= hi]
    hint = "; " + " or ".join(hints) if hints else \
        "; check robot.mass_mg and robot.body_length_mm and their units"
    text = (f"{m:g} mg for a body {length:g} mm long is {rho:.2g} mg per mm^3 of its "
            f"{length:g} mm cube")
    if rho > DENSEST_MG_MM3:
        return [Problem("dataset.yaml", "key robot.mass_mg", f"{text}, denser than osmium "
                        f"({DENSEST_MG_MM3:g}): not a mass in mg for that length{hint}")]
    if rho < LIGHTEST_BODY_MG_MM3:
        return [Problem("dataset.yaml", "key robot.mass_mg", f"{text}, less than any solid "
                        f"body that long ({LIGHTEST_BODY_MG_MM3:g}): not a mass in mg for that "
                        f"length{hint}")]
    return [Problem("dataset.yaml", "key robot.mass_mg", f"{text}, outside the typical "
                    f"{lo:.2g}-{hi:.2g} of a small robot{hint}", WARNING)]


# --- helpers -----------------------------------------------------------------------------

def _suggest(value: str, options: tuple[str, ...] | list[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest of ``options``, else ``""``."""
    return _suggest_cached(value, tuple(options))


@lru_cache(maxsize=4096)
def _suggest_cached(value: str, options: tuple[str, ...]) -> str:
    close = difflib.get_close_matches(value, list(options), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _parse_float(cell: str) -> float | None:
    """A trials.csv number through the data files' one parser (``parse_number``); None
    for anything else (``1_0``, ``infinity``, non-ASCII digits, ...)."""
    v, why = parse_number(cell)
    return None if why else v


def check_relpath(root: Path, rel: str,
                  cache: PathCache | None = None) -> tuple[Path | None, str | None]:
    """Resolve a dataset-relative path; ``(path, None)`` or ``(None, reason)``: the one
    resolver :func:`threep_analysis.io.paths.resolve_in` (``cache`` for many paths)."""
    return resolve_in(root, rel, cache)


def file_kind(rel: str) -> str:
    """``xypts``, ``xyzpts``, ``xyzres`` (by DLTdv file-name suffix) or ``force`` (.csv)."""
    name = rel.lower()
    for k in ("xyzres", "xyzpts", "xypts"):
        if name.endswith(f"{k}.csv"):
            return k
    return "force" if name.endswith(".csv") else "other"


@dataclass
class TrialRow:
    """A trials.csv row as parsed by the validator (numbers NaN when empty/invalid)."""

    row: int
    trial: str
    experiment: str
    setup: str
    frequency_hz: float
    amplitude: float
    rate_hz: float
    file: str
    calibration: str
    usable: bool = True
    extra: dict = field(default_factory=dict)


def _get(meta: Any, *keys: str) -> Any:
    cur = meta
    for k in keys:
        if not isinstance(cur, dict) or k not in cur:
            return None
        cur = cur[k]
    return cur


# --- trials.csv --------------------------------------------------------------------------

TRIAL_NUMBER_COLUMNS = ("frequency_hz", "amplitude", "rate_hz")
"""The numeric columns of trials.csv (their decimal mark follows the file's dialect)."""
MAX_TRIALS = 100_000
"""Most rows trials.csv may have (a dataset of the paper has ~100)."""
MAX_TRIAL_ROW_BYTES = 160
"""Bytes one trials.csv row may need on average (id, experiment, setup, three numbers, two
paths and a note, generously): a file larger than ``64 KiB + MAX_TRIALS x this`` (~16 MB)
cannot be a trial table and is refused before it is read."""
MAX_TRIALS_BYTES = 65536 + MAX_TRIALS * MAX_TRIAL_ROW_BYTES


def _trials_bounds(path: Path) -> list[Issue]:
    """The data files' bounds for trials.csv, checked before anything is read whole: a
    regular file, its size (:data:`MAX_TRIALS_BYTES`) and its header row (at most
    ``MAX_HEADER_BYTES``, twice that for UTF-16; ``MAX_COLUMNS`` cells are checked by
    the caller). NUL bytes are refused by the caller before pandas."""
    if not path.is_file():
        return [Issue("", f"file {not_regular(path) or 'not found'}")]
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(2 * MAX_HEADER_BYTES + 2)
    except OSError as exc:
        return [Issue("", f"cannot read file ({exc.strerror or type(exc).__name__})")]
    if size > MAX_TRIALS_BYTES:
        return [Issue("", f"file is {size} bytes, more than a trial table may need (limit "
                      f"{MAX_TRIALS_BYTES} bytes: {MAX_TRIALS} trials of "
                      f"{MAX_TRIAL_ROW_BYTES} bytes); not read")]
    wide = 2 if head[:2] in (b"\xff\xfe", b"\xfe\xff") else 1
    ends = [k for k in (head.find(b"\n"), head.find(b"\r")) if k >= 0]
    if (min(ends) if ends else len(head)) > wide * MAX_HEADER_BYTES:
        return [Issue("row 1", f"header row longer than {MAX_HEADER_BYTES} characters "
                      "(not a trial table); not read")]
    return []


def read_trials_raw(path: Path) -> tuple[pd.DataFrame | None, list[Issue]]:
    """trials.csv as strings (stripped; all-empty rows after the last trial dropped), or
    ``(None, issues)`` if it cannot be parsed.

    Spreadsheet dialects as for the data files (``io._table.read_dialect``): ``;`` or
    tab separators, UTF-16 with a BOM; with ``;``/tab separators a decimal comma in the
    numeric columns is read as a point, and a ``.`` there in a decimal-comma table is
    refused (row and column named, the table otherwise returned).

    Bounded like the data files before pandas sees it (:func:`_trials_bounds`; NUL bytes
    anywhere and more than :data:`MAX_TRIALS` rows are refused too)."""
    bounds = _trials_bounds(path)
    if bounds:
        return None, bounds
    dialect, issues = read_dialect(path)
    if dialect is None:
        return None, issues
    text, raw, why = read_text(path)
    if text is None:
        if why is not None and why.message.startswith("not UTF-8"):
            try:
                raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                return None, [Issue("", f"cannot parse CSV (not UTF-8 text: {exc}; a "
                                    "spreadsheet's 'CSV' in a Windows code page? save as "
                                    "'CSV UTF-8')")]
        return None, [why]
    n_lines = text.count("\n") + text.count("\r") - text.count("\r\n")
    if n_lines > MAX_TRIALS + 1:
        return None, [Issue("", f"{n_lines} lines, more than a header and {MAX_TRIALS} "
                            "trials; not read")]
    n_cells = text.partition("\n")[0].count(dialect.sep) + 1
    if n_cells > MAX_COLUMNS:
        return None, [Issue("row 1", f"{n_cells} header cells, more than the limit "
                            f"{MAX_COLUMNS}; not read")]
    try:
        df = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False, na_filter=False,
                         sep=dialect.sep, skip_blank_lines=True)
    except pd.errors.EmptyDataError:
        return None, [Issue("", "file is empty (expected a header row and one row per trial)")]
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as exc:
        msg = str(exc)
        m = re.search(r"line (\d+), saw (\d+)", msg)
        if m:
            hint = ("; a decimal comma in a ','-separated file? save with '.' decimals or "
                    "';' separators" if dialect.sep == "," else "")
            return None, [Issue(f"row {m.group(1)}",
                                f"{m.group(2)} cells, more than the header has{hint}")]
        return None, [Issue("", f"cannot parse CSV ({msg.strip()})")]
    df.columns = [str(c).strip() for c in df.columns]
    for c in df.columns:
        df[c] = df[c].astype(str).str.strip()
    filled = np.flatnonzero((df != "").any(axis=1).to_numpy())
    n = int(filled[-1]) + 1 if filled.size else 0
    if n < len(df):  # empty rows (",,,,,,") after the last trial: a spreadsheet's export
        df = df.iloc[:n].copy()
    num = [c for c in TRIAL_NUMBER_COLUMNS if c in df.columns]
    mark = decimal_mark((x for c in num for x in df[c]), dialect)
    issues = []
    if mark == ",":
        for c in num:
            cells = df[c].tolist()
            for i, cell in enumerate(cells):
                cells[i], why = point_decimal(cell, mark)
                if why:
                    issues.append(Issue(f"row {i + 2}, column {c}", why))
            df[c] = cells
    return df, issues


def _nr(what: str, p: Path | None) -> str | None:
    """``"<what> is not a regular file (a FIFO); expected a text file"`` for a folder,
    FIFO, socket or device at ``p`` (never opened), else None (the caller says "not
    found")."""
    why = not_regular(p) if p is not None else None
    return None if why is None else f"{what} {why}; expected a text file".lstrip()


def _check_trials(root: Path, probs: list[Problem], path: Path) -> list[TrialRow]:
    f = "trials.csv"
    df, issues = read_trials_raw(path)
    probs += [Problem(f, i.location, i.message) for i in issues]
    if df is None:
        return []
    cols = list(df.columns)
    for c in REQUIRED_COLUMNS:
        if c not in cols:
            probs.append(Problem(f, "row 1", f"missing column {c!r}"
                                 + _suggest(c, [x for x in cols if x not in REQUIRED_COLUMNS])))
    allowed = REQUIRED_COLUMNS + OPTIONAL_COLUMNS
    extra = set(extra_columns(cols))
    for j, c in enumerate(cols):
        if c not in allowed and c not in extra:
            probs.append(Problem(f, f"row 1, column {j + 1}",
                                 f"unknown column {c!r} (allowed: {', '.join(allowed)}, and "
                                 "extra columns with a plain name not close to one of "
                                 "these)" + _suggest(c, allowed)))
        elif cols.index(c) != j:
            probs.append(Problem(f, f"row 1, column {j + 1}", f"duplicate column {c!r}"))
    if len(df) == 0:
        probs.append(Problem(f, "", "no trials (the table has a header but no rows)"))
    rows: list[TrialRow] = []
    seen_ids: dict[str, int] = {}
    seen_files: dict[object, tuple[int, str, str]] = {}

    columns = {c: df[c].tolist() for c in df.columns}  # plain lists: df.at per cell is slow
    empty = [""] * len(df)

    resolved: dict[str, tuple[Path | None, str | None, bool]] = {}
    dir_cache = PathCache()

    def resolve(rel: str) -> tuple[Path | None, str | None, bool]:
        """check_relpath + is_file, once per distinct path of the table."""
        hit = resolved.get(rel)
        if hit is None:
            p, why = resolve_in(root, rel, dir_cache)
            known = dir_cache.is_file.get(str(p)) if p is not None else None
            is_file = known if known is not None else p is not None and p.is_file()
            hit = resolved[rel] = (p, why, is_file)
        return hit

    has = set(df.columns)

    names = ("trial", "experiment", "setup", "frequency_hz", "amplitude", "rate_hz", "file",
             "calibration")
    for i, cells in enumerate(zip(*(columns.get(c, empty) for c in names), strict=True)):
        r = i + 2
        trial, experiment, setup, fs, amp_s, rate_s, file, calibration = cells
        tr = TrialRow(r, trial, experiment, setup, np.nan, np.nan, np.nan, file, calibration)
        loc = f"row {r}, column "
        if "trial" in has:
            if tr.trial == "":
                probs.append(Problem(f, loc + "trial", "empty trial id"))
                tr.usable = False
            elif not TRIAL_ID.match(tr.trial):
                probs.append(Problem(f, loc + "trial", f"trial id {tr.trial!r} may only contain "
                                     "letters, digits, '_' and '-'"))
            elif len(tr.trial) > MAX_TRIAL_ID_CHARS:
                probs.append(Problem(f, loc + "trial", f"trial id of {len(tr.trial)} characters, "
                                     f"more than {MAX_TRIAL_ID_CHARS} (ids become file names); "
                                     "shorten it"))
            elif tr.trial.startswith("-"):
                probs.append(Problem(f, loc + "trial", f"trial id {tr.trial!r} starts with '-' "
                                     "(it would read as an option on a command line); start "
                                     "it with a letter or digit"))
            if tr.trial in seen_ids and tr.trial != "":
                probs.append(Problem(f, loc + "trial", f"duplicate trial id {tr.trial!r} "
                                     f"(also in row {seen_ids[tr.trial]})"))
            seen_ids.setdefault(tr.trial, r)
        exp_ok = tr.experiment in EXPERIMENTS
        if "experiment" in has and not exp_ok:
            probs.append(Problem(f, loc + "experiment",
                                 f"unknown experiment {tr.experiment!r} (expected one of "
                                 f"{', '.join(EXPERIMENTS)}){_suggest(tr.experiment, EXPERIMENTS)}"))
        if "setup" in has and tr.setup not in SETUPS:
            probs.append(Problem(f, loc + "setup", f"unknown setup {tr.setup!r} (expected one "
                                 f"of {', '.join(SETUPS)}){_suggest(tr.setup, SETUPS)}"))
        elif exp_ok and tr.setup not in ALLOWED_SETUPS[tr.experiment]:
            probs.append(Problem(f, loc + "setup", f"setup {tr.setup!r} is not allowed for "
                                 f"{tr.experiment} (allowed: "
                                 f"{', '.join(ALLOWED_SETUPS[tr.experiment])})"))
        driven = tr.experiment in DRIVEN
        # numbers
        for c, s in (("frequency_hz", fs), ("amplitude", amp_s), ("rate_hz", rate_s)):
            if s == "" or c not in has:
                continue
            v = _parse_float(s)
            if v is None or not math.isfinite(v):
                probs.append(Problem(f, loc + c, f"not a number: {s!r}"))
            else:
                setattr(tr, c, v)
        if exp_ok and "frequency_hz" in has:
            if driven and fs == "":
                probs.append(Problem(f, loc + "frequency_hz", f"missing drive frequency "
                                     f"({tr.experiment} is driven; give frequency_hz > 0)"))
            elif driven and math.isfinite(tr.frequency_hz) and tr.frequency_hz <= 0:
                probs.append(Problem(f, loc + "frequency_hz",
                                     f"frequency_hz must be > 0, got {fs}"))
            elif not driven and fs != "":
                probs.append(Problem(f, loc + "frequency_hz", f"must be empty for "
                                     f"{tr.experiment} (the robot is not driven), got {fs!r}"))
        if exp_ok and "amplitude" in has:
            a = tr.amplitude
            if driven and amp_s == "":
                probs.append(Problem(f, loc + "amplitude", "missing amplitude (fraction of full "
                                     f"drive in [0, 1]; {tr.experiment} is driven)"))
            elif driven and math.isfinite(a) and not 0.0 <= a <= 1.0:
                hint = " (a fraction of full drive, not a percentage)" if 1 < a <= 100 else ""
                probs.append(Problem(f, loc + "amplitude",
                                     f"amplitude {amp_s} is outside [0, 1]{hint}"))
            elif not driven and amp_s != "" and math.isfinite(a) and a != 0.0:
                probs.append(Problem(f, loc + "amplitude", f"must be empty or 0 for "
                                     f"{tr.experiment} (the robot is not driven), got {amp_s!r}"))
        if "rate_hz" in has:
            if rate_s == "":
                probs.append(Problem(f, loc + "rate_hz", "missing rate_hz (camera frame rate or "
                                     "force sampling rate, > 0)"))
            elif math.isfinite(tr.rate_hz) and tr.rate_hz <= 0:
                probs.append(Problem(f, loc + "rate_hz", f"rate_hz must be > 0, got {rate_s}"))
        if driven and tr.frequency_hz > 0 and tr.rate_hz > 0 and \
                tr.rate_hz < MIN_SAMPLES_PER_CYCLE * tr.frequency_hz:
            probs.append(Problem(f, loc + "rate_hz", f"rate_hz {tr.rate_hz:g} is below "
                                 f"{MIN_SAMPLES_PER_CYCLE:g} x frequency_hz ({tr.frequency_hz:g}); "
                                 "a drive cycle cannot be resolved (columns swapped?)"))
        # files
        duplicate = False
        if "file" in has:
            if tr.file == "":
                probs.append(Problem(f, loc + "file", "empty file path"))
                tr.usable = False
            else:
                p, why, is_file = resolve(tr.file)
                if why:
                    probs.append(Problem(f, loc + "file", why))
                    tr.usable = False
                elif not is_file:
                    probs.append(Problem(f, loc + "file", _nr(f"file {tr.file!r}", p)
                                         or f"file {tr.file!r} not found"))
                    tr.usable = False
                else:
                    # the same data under two trials: same path, a symlink inside the
                    # folder, or a hard link (same device and inode)
                    key = same_file_key(p) or p.as_posix()
                    if key in seen_files:
                        r0, t0, f0 = seen_files[key]
                        how = "the same file" if f0 == tr.file else f"the same data as {f0!r} " \
                            "(a link or copy by link)"
                        probs.append(Problem(f, loc + "file", f"file {tr.file!r} of trial "
                                             f"{tr.trial!r} is {how}, also used by trial "
                                             f"{t0!r} (row {r0}); the same data would be "
                                             "counted twice"))
                        duplicate = True
                    seen_files.setdefault(key, (r, tr.trial, tr.file))
                if exp_ok and tr.usable:
                    kind = file_kind(tr.file)
                    if kind not in FILE_KINDS[tr.experiment]:
                        probs.append(Problem(f, loc + "file",
                                             _kind_message(tr, kind, Path(p) if p else None)))
                        tr.usable = False
                if duplicate:
                    tr.usable = False  # its data file is checked with the first row
        else:
            tr.usable = False
        if tr.calibration:
            p, why, is_file = resolve(tr.calibration)
            if why:
                probs.append(Problem(f, loc + "calibration", why))
            elif not is_file:
                probs.append(Problem(f, loc + "calibration",
                                     _nr(f"calibration file {tr.calibration!r}", p)
                                     or f"calibration file {tr.calibration!r} not found"))
        if not exp_ok:
            tr.usable = False
        rows.append(tr)
    _check_rates(rows, probs)
    return rows


RATE_CONDITION_RATIO = 1.25
"""A trial whose ``rate_hz`` differs by more than this factor from the most common
``rate_hz`` of the other trials of its condition gets a warning (see
:func:`_check_rates`)."""


def _check_rates(rows: list[TrialRow], probs: list[Problem]) -> None:
    """Warn about a trial whose frame/sampling rate is out of line with its condition.

    A condition is (experiment, setup, frequency_hz, amplitude). Speeds scale with
    ``rate_hz``, so a mistyped rate (one trial at 1000 Hz among 500 Hz ones) doubles that
    trial's speed. It is a warning, not an error: a lab may film one trial faster on
    purpose, and then the data are right; the report and the run log name the trial, its
    rate and the usual one so a mistake is caught. The reference is the most common rate
    of the condition (on a tie, the first trial's); one pass over the table."""
    from collections import Counter

    groups: dict[tuple, list[TrialRow]] = {}
    for tr in rows:
        if tr.experiment in EXPERIMENTS and math.isfinite(tr.rate_hz) and tr.rate_hz > 0:
            key = (tr.experiment, tr.setup, tr.frequency_hz if math.isfinite(tr.frequency_hz)
                   else None, tr.amplitude if math.isfinite(tr.amplitude) else None)
            groups.setdefault(key, []).append(tr)
    for (exp, setup, freq, amp), members in groups.items():
        if len(members) < 2:
            continue
        # the most common rate; on a tie the one seen first (Counter keeps insertion order)
        usual, n_usual = Counter(t.rate_hz for t in members).most_common(1)[0]
        cond = f"{exp}, {setup}" + (f", {freq:g} Hz" if freq is not None else "") + \
            (f", amplitude {amp:g}" if amp is not None else "")
        for t in members:
            ratio = t.rate_hz / usual
            if ratio > RATE_CONDITION_RATIO or ratio < 1.0 / RATE_CONDITION_RATIO:
                probs.append(Problem("trials.csv", f"row {t.row}, column rate_hz",
                                     f"rate_hz {t.rate_hz:g} is {ratio:.3g} x the {usual:g} Hz "
                                     f"of {n_usual} other trial(s) of the same condition "
                                     f"({cond}); speeds scale with rate_hz: check it (used "
                                     "as given)", WARNING))


def _kind_message(tr: TrialRow, kind: str, path: Path | None) -> str:
    want = {"xypts": "a DLTdv *xypts.csv", "xyzpts": "a DLTdv *xyzpts.csv",
            "force": "a force CSV (time_s, force_mN" + (", stage_mm)" if
                                                        tr.experiment == "claw_drag" else ")")}
    expected = " or ".join(want[k] for k in FILE_KINDS[tr.experiment])
    got = {"xypts": "a DLTdv 2-D xypts file", "xyzpts": "a DLTdv 3-D xyzpts file",
           "xyzres": "a DLTdv residual file (xyzres)", "force": "a plain CSV",
           "other": "not a .csv file"}[kind]
    if kind == "force" and path is not None:
        try:
            with open(path, encoding="utf-8-sig") as fh:
                head = fh.readline(65536)  # bounded: the header row is all we need
            if "force_mN" in head or "time_s" in head:
                got = "a force trace"
        except (OSError, UnicodeDecodeError):
            pass
    if tr.experiment == "transmission_bench" and kind == "xyzpts":
        got += " (bench tracks are single-camera 2-D xypts)"
    if re.search(r"(xypts|xyzpts)\.tsv$", tr.file, flags=re.IGNORECASE):
        got += (" (an Argus sparse save, Row/Column/Entry: save the tracks unchecking the "
                "clicker's sparse output to get the dense -xypts.csv)")
    return f"{tr.experiment} needs {expected}; {tr.file!r} is {got}"


# --- dataset.yaml vs trials --------------------------------------------------------------

def _check_meta_against_trials(root: Path, meta: dict, rows: list[TrialRow],
                               probs: list[Problem]) -> None:
    f = "dataset.yaml"
    used = {r.experiment for r in rows if r.experiment in EXPERIMENTS}
    points = meta.get("points") if isinstance(meta.get("points"), dict) else {}
    for exp in TRACKED:
        if exp not in used:
            continue
        pm = points.get(exp)
        if not isinstance(pm, dict):
            probs.append(Problem(f, f"key points.{exp}", f"missing point map for {exp} (needs "
                                 f"roles {', '.join(ROLES[exp])})"))
            continue
        optional = OPTIONAL_ROLES.get(exp, ())
        any_of = ANY_OF_ROLES.get(exp, ())
        need = [r for r in ROLES[exp] if r not in optional and r not in any_of]
        if any_of and not any(r in pm for r in any_of):
            probs.append(Problem(f, f"key points.{exp}", f"the {exp} point map names none of "
                                 f"{', '.join(any_of)} (needs at least one: a sweep may "
                                 "track one output)"))
        names: dict[str, str] = {}
        for role in ROLES[exp]:
            name = pm.get(role)
            if isinstance(name, str) and name in names:
                probs.append(Problem(f, f"key points.{exp}.{role}", f"point {name!r} is "
                                     f"named for two roles ({names[name]}, {role}); one "
                                     f"point tracked for {exp}? name it for one role only"))
            elif isinstance(name, str):
                names[name] = role
        for role in need:
            if role not in pm:
                probs.append(Problem(f, f"key points.{exp}.{role}", f"missing role {role!r} in "
                                     f"the {exp} point map (needs {', '.join(need)}"
                                     + (f"; {' and '.join(optional)} optional, together)"
                                        if optional else ")")))
        have = [r for r in optional if r in pm]
        if have and len(have) < len(optional):
            lack = [r for r in optional if r not in pm]
            probs.append(Problem(f, f"key points.{exp}.{lack[0]}", f"missing role {lack[0]!r} "
                                 f"in the {exp} point map: {' and '.join(optional)} go "
                                 f"together (give both, or neither for {exp} without claw "
                                 "tracks)"))
    cams_2d = [r for r in rows if r.usable and r.experiment in ("locomotion", "stopping")
               and file_kind(r.file) == "xypts"]
    cams = _get(meta, "instruments", "cameras")
    if cams_2d and not isinstance(cams, dict):
        probs.append(Problem(f, "key instruments.cameras", "missing camera section; needed "
                             f"because {len(cams_2d)} trial(s) are 2-D xypts tracks "
                             f"(e.g. {cams_2d[0].trial!r})"))
    if isinstance(cams, dict):
        h = cams.get("image_height_px")
        count = cams.get("count")
        if cams.get("image_origin") == "top_left" and not isinstance(h, list):
            probs.append(Problem(f, "key instruments.cameras.image_height_px",
                                 "required when image_origin is top_left (one height per camera)"))
        elif isinstance(h, list) and isinstance(count, int) and not isinstance(count, bool) \
                and len(h) != count:  # more heights than cameras as well as fewer
            probs.append(Problem(f, "key instruments.cameras.image_height_px",
                                 f"{len(h)} height{'s' if len(h) != 1 else ''} for {count} "
                                 "cameras (one per camera, in the calibration's order)"))
    bench_2d = [r for r in rows if r.usable and r.experiment in BENCH
                and file_kind(r.file) == "xypts"]
    if bench_2d and _get(meta, "instruments", "bench_camera", "mm_per_px") is None:
        probs.append(Problem(f, "key instruments.bench_camera.mm_per_px", "missing bench-camera "
                             f"scale; needed for the single-camera bench tracks (e.g. "
                             f"{bench_2d[0].trial!r})"))
    bc = _get(meta, "instruments", "bench_camera")
    if isinstance(bc, dict) and bc.get("image_origin") == "top_left" and \
            bc.get("image_height_px") is None:
        probs.append(Problem(f, "key instruments.bench_camera.image_height_px",
                             "required when the bench camera's image_origin is top_left"))
    force_rows = [r for r in rows if r.experiment in FORCE]
    if force_rows and _get(meta, "instruments", "force_sensor", "rating_mN") is None:
        probs.append(Problem(f, "key instruments.force_sensor.rating_mN", "missing force-sensor "
                             f"rating; needed for the force trials (e.g. {force_rows[0].trial!r})"))


# --- data files --------------------------------------------------------------------------

class _Ctx:
    """Per-validation caches (calibrations are shared by many trials)."""

    def __init__(self, root: Path, meta: dict, probs: list[Problem]) -> None:
        self.root = root
        self.meta = meta
        self.probs = probs
        self.coefs: dict[str, np.ndarray | None] = {}
        self.profiles: dict[str, CameraProfile | None] = {}
        self.strokes: dict[str, list[tuple[float, str, str | None]]] = {}
        """Bench/sweep stroke checks per experiment: (frequency_hz, file, problem)."""

    def rel(self, p: Path) -> str:
        try:
            return p.resolve().relative_to(self.root.resolve()).as_posix()
        except ValueError:
            return str(p)

    def add(self, file: str, issues: list[Issue]) -> None:
        self.probs += [Problem(file, i.location, i.message,
                               "warning" if i.warning else "error") for i in issues]

    def calibration(self, rel: str) -> np.ndarray | None:
        if rel in self.coefs:
            return self.coefs[rel]
        p, why = check_relpath(self.root, rel)
        if why:
            self.coefs[rel] = None
            return None  # path problem already reported where the path was given
        if not p.is_file():  # reported where the path was given (dataset.yaml/trials.csv)
            self.coefs[rel] = None
            return None
        coefs, issues = scan_coefs(p)
        self.add(rel, issues)
        count = _get(self.meta, "instruments", "cameras", "count")
        if coefs is not None and isinstance(count, int) and coefs.shape[1] != count:
            self.probs.append(Problem(rel, "", f"{coefs.shape[1]} camera column(s) but "
                                      f"dataset.yaml instruments.cameras.count is {count}"))
        self.coefs[rel] = coefs
        return coefs

    def profile(self) -> CameraProfile | None:
        """The dataset's camera profile (``instruments.cameras.profile``), None if not
        declared or refused (its problems reported once, under its own name)."""
        rel = _get(self.meta, "instruments", "cameras", "profile")
        if not isinstance(rel, str):
            return None
        if rel in self.profiles:
            return self.profiles[rel]
        p, why = check_relpath(self.root, rel)
        prof = None
        if not why and p is not None and p.is_file():  # else reported at dataset.yaml
            count = _get(self.meta, "instruments", "cameras", "count")
            n = count if isinstance(count, int) and not isinstance(count, bool) else None
            prof, issues = scan_profile(p, n)
            self.add(rel, issues)
        self.profiles[rel] = prof
        return prof


def _number(meta: Any, *keys: str) -> float | None:
    v = _get(meta, *keys)
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) and \
        math.isfinite(v) and v > 0 else None


def _check_scale(ctx: _Ctx, rel: str, tr: TrialRow, xyz: dict[str, np.ndarray]) -> None:
    """Lengths of a 3-D track against the robot's declared size (io.units owns the unit).

    ``xyz``: the trial's points in the declared ``units.length``; converted to mm by
    :func:`threep_analysis.io.units.to_mm` first, as ingest does. Locomotion: median
    body-to-claw distance in body lengths; stopping: deceleration of the slide to rest in
    g (a friction coefficient); transmission sweep: output stroke against eq. 3 of the
    declared transmission (recorded, reported by :func:`_report_strokes`). A factor-10
    mismatch is a problem naming the likely unit."""
    unit = length_unit(ctx.meta)
    per = MM_PER_UNIT[unit]
    mm = points_to_mm(xyz, unit)
    body_len = _number(ctx.meta, "robot", "body_length_mm")
    msg = None
    if tr.experiment == "locomotion" and body_len and "body" in mm:
        d = [np.linalg.norm(mm[r] - mm["body"], axis=1) for r in ("claw_front", "claw_rear")
             if r in mm]
        d = np.concatenate(d) if d else np.empty(0)
        d = d[np.isfinite(d)]
        if d.size:
            med = float(np.median(d))
            msg = unit_mismatch("median body-to-claw distance", med / per, unit, unit,
                                med / body_len, "body lengths", TYPICAL_CLAW_DISTANCE_BL)
    elif tr.experiment == "stopping" and "body" in mm and math.isfinite(tr.rate_hz):
        a = slide_deceleration_mm_s2(mm["body"], tr.rate_hz)
        if a is not None:
            msg = unit_mismatch("deceleration of the slide to rest", a / per, unit,
                                f"{unit}/s^2", a / G_MM_S2, "g (a sliding friction "
                                "coefficient)", TYPICAL_SLIDING_FRICTION)
    elif tr.experiment == "transmission_sweep" and math.isfinite(tr.amplitude) and \
            tr.amplitude > 0:
        from threep_analysis.model.kinematics import output_displacement_mm

        link = _number(ctx.meta, "robot", "link_length_mm")
        alpha0 = _number(ctx.meta, "robot", "alpha0_deg")
        a_in = _number(ctx.meta, "robot", "input_amplitude_um")
        if link and alpha0 and a_in:
            want = float(output_displacement_mm(tr.amplitude * a_in * UM_TO_MM, link, alpha0))
            strokes = [s for s in (stroke_mm(v) for v in mm.values()) if s is not None]
            if strokes and want > 0:
                got = float(np.median(strokes))
                why = unit_mismatch("output stroke", got / per, unit, unit, got / want,
                                    "x the stroke of the declared transmission (eq. 3)",
                                    TYPICAL_STROKE_RATIO)
                ctx.strokes.setdefault(tr.experiment, []).append((tr.frequency_hz, rel, why))
    if msg:
        ctx.probs.append(Problem(rel, "", msg))


def _check_bench_scale(ctx: _Ctx, rel: str, tr: TrialRow, uv: dict[str, np.ndarray]) -> None:
    """Strokes of single-camera bench tracks (pixels x ``bench_camera.mm_per_px``, a
    declared mm quantity) against the robot: the bench input against ``amplitude`` x
    ``robot.input_amplitude_um``, sweep outputs against eq. 3. Recorded per trial and
    reported at the lowest drive frequency (:func:`_report_strokes`)."""
    from threep_analysis.model.kinematics import output_displacement_mm

    key = "instruments.bench_camera.mm_per_px"
    scale = _number(ctx.meta, "instruments", "bench_camera", "mm_per_px")
    a_in = _number(ctx.meta, "robot", "input_amplitude_um")
    if not scale or not a_in or not math.isfinite(tr.amplitude) or tr.amplitude <= 0:
        return
    want_in = tr.amplitude * a_in * UM_TO_MM
    if tr.experiment == "transmission_bench":
        roles, want, name = ("input",), want_in, "x amplitude x robot.input_amplitude_um"
    else:
        link = _number(ctx.meta, "robot", "link_length_mm")
        alpha0 = _number(ctx.meta, "robot", "alpha0_deg")
        if not link or not alpha0:
            return
        roles = ("output_front", "output_rear")
        want = float(output_displacement_mm(want_in, link, alpha0))
        name = "x the stroke of the declared transmission (eq. 3)"
    strokes = [s for s in (stroke_mm(uv[r][:, 0, :] * scale) for r in roles if r in uv)
               if s is not None]
    if strokes and want > 0:
        got = float(np.median(strokes))
        what = "input stroke" if tr.experiment == "transmission_bench" else "output stroke"
        why = scale_mismatch(what, got, got / want, name, TYPICAL_STROKE_RATIO, key)
        ctx.strokes.setdefault(tr.experiment, []).append((tr.frequency_hz, rel, why))


def _report_strokes(ctx: _Ctx) -> None:
    """The stroke checks of the bench and sweep, at each experiment's lowest drive
    frequency only: there the actuator follows its drive, while at higher frequencies
    its roll-off or a resonance may change the stroke several-fold."""
    for exp, entries in ctx.strokes.items():
        f0 = min(e[0] for e in entries)
        for f, rel, msg in entries:
            if f == f0 and msg:
                ctx.probs.append(Problem(rel, "", f"{msg} (checked at the lowest {exp} drive "
                                         f"frequency, {f0:g} Hz)"))


def _check_coordinates(ctx: _Ctx, rel: str, name: str, role: str, xyz: np.ndarray) -> None:
    """A tracked point with one coordinate never tracked (all NaN): the column is empty
    (a DLTdv export with a coordinate lost, a spreadsheet that blanked a column), so the
    point's position is unknown in every frame. 3-D ``(frames, 3)``: X, Y, Z; 2-D
    ``(frames, cameras, 2)``: X or Y of a camera that tracks the point's other coordinate
    (a camera that never saw the point at all is allowed)."""
    if xyz.ndim == 2:
        empty = [(f"{name}_{c}", c) for j, c in enumerate("XYZ")
                 if j < xyz.shape[1] and not np.isfinite(xyz[:, j]).any()]
    else:
        seen = np.isfinite(xyz).any(axis=0)  # (cameras, 2)
        empty = [(f"{name}_cam{k + 1}_{c}", f"{c} in camera {k + 1}")
                 for k in range(xyz.shape[1]) if seen[k].any()
                 for j, c in enumerate("XY") if not seen[k, j]]
    for col, what in empty:
        ctx.probs.append(Problem(rel, f"column {col}", f"coordinate {what} of point {name!r} "
                                 f"(role {role}) is never tracked (all frames NaN) while its "
                                 "other coordinates are; the column was lost or blanked"))


def _check_track(ctx: _Ctx, tr: TrialRow) -> None:
    p, why = resolve_in(ctx.root, tr.file)
    if why or p is None:
        return  # reported at trials.csv
    kind = file_kind(tr.file)
    rel = tr.file
    pm = _get(ctx.meta, "points", tr.experiment)
    pm = pm if isinstance(pm, dict) else {}
    roles = {role: name for role, name in pm.items() if role in ROLES[tr.experiment]
             and isinstance(name, str)}
    count = _get(ctx.meta, "instruments", "cameras", "count")
    cams_meta = _get(ctx.meta, "instruments", "cameras")
    max_cams = count if isinstance(count, int) and not isinstance(count, bool) and \
        count >= 1 else None
    heights = None
    if isinstance(cams_meta, dict) and tr.experiment not in BENCH:
        heights = cams_meta.get("image_height_px")
    if tr.experiment in BENCH:
        bh = _get(ctx.meta, "instruments", "bench_camera", "image_height_px")
        heights = [bh] if isinstance(bh, int | float) else None
        max_cams = None
    if kind == "xypts":
        pts, issues = scan_xypts(p, max_cams, heights if isinstance(heights, list) else None)
    else:
        pts, issues = scan_xyzpts(p)
    ctx.add(rel, issues)
    if issues:
        return
    n_frames = next(iter(pts.values())).shape[0] if pts else 0
    if n_frames < 2:
        ctx.probs.append(Problem(rel, "", f"{n_frames} frame(s); a track needs at least 2"))
        return
    for role, name in roles.items():
        if name not in pts:
            ctx.probs.append(Problem(rel, "row 1", f"point {name!r} (role {role} in dataset.yaml "
                                     f"points.{tr.experiment}) is not in the file (it has "
                                     f"{', '.join(pts) or 'no points'})"))
        elif not np.isfinite(pts[name]).any():
            ctx.probs.append(Problem(rel, "", f"point {name!r} (role {role}) is never tracked "
                                     "(all frames NaN)"))
        else:
            _check_coordinates(ctx, rel, name, role, pts[name])
    _check_offsets(ctx, rel, pts, kind, n_frames)
    if tr.experiment in DRIVEN and tr.frequency_hz > 0 and tr.rate_hz > 0:
        dur = n_frames / tr.rate_hz
        if dur < 1.0 / tr.frequency_hz:
            ctx.probs.append(Problem(rel, "", f"{n_frames} frames at {tr.rate_hz:g} Hz span "
                                     f"{dur:.4g} s, less than one drive cycle at "
                                     f"{tr.frequency_hz:g} Hz (wrong rate_hz or truncated file?)"))
    present = {role: pts[name] for role, name in roles.items()
               if name in pts and np.isfinite(pts[name]).any()}
    if kind == "xyzpts":
        _check_scale(ctx, rel, tr, present)
        for k in ("xyzres", "xypts"):
            sp, srel = _sibling(ctx, rel, k)
            if sp is None or srel is None:
                continue
            if k == "xyzres":
                sib, sissues = scan_xyzres(sp)
            else:
                sib, sissues = scan_xypts(sp, max_cams,
                                          heights if isinstance(heights, list) else None)
            ctx.add(srel, sissues)
            if sib:
                n_sib = next(iter(sib.values())).shape[0]
                if n_sib != n_frames:
                    ctx.probs.append(Problem(srel, "", f"{n_sib} frames but {rel} has "
                                             f"{n_frames}"))
                missing = [nm for nm in roles.values() if nm in pts and nm not in sib]
                if missing:
                    ctx.probs.append(Problem(srel, "row 1", f"lacks point(s) {', '.join(missing)}"
                                             f" that {rel} has"))
        return
    n_cams = next(iter(pts.values())).shape[1]
    if tr.experiment in BENCH:
        if n_cams != 1:
            ctx.probs.append(Problem(rel, "row 1", f"{n_cams} cameras; bench tracks are "
                                     "single-camera xypts (pt*_cam1_X, pt*_cam1_Y only)"))
        else:
            _check_bench_scale(ctx, rel, tr, present)
        return
    # 2-D multi-camera tracks to be reconstructed
    if n_cams < 2:
        ctx.probs.append(Problem(rel, "row 1", f"{n_cams} camera; 3-D reconstruction needs "
                                 "at least 2 cameras"))
        return
    if isinstance(count, int) and n_cams != count:
        ctx.probs.append(Problem(rel, "row 1", f"{n_cams} cameras in the file but dataset.yaml "
                                 f"instruments.cameras.count is {count}"))
    for role, a in present.items():
        seen2 = (np.isfinite(a).all(axis=2).sum(axis=1) >= 2)
        if not seen2.any():
            ctx.probs.append(Problem(rel, "", f"point {roles[role]!r} (role {role}) is never seen "
                                     "by two cameras in the same frame; it cannot be "
                                     "reconstructed"))
    cal_rel = tr.calibration or _get(ctx.meta, "instruments", "cameras", "calibration")
    if not isinstance(cal_rel, str):
        return
    coefs = ctx.calibration(cal_rel)
    if coefs is None:
        return
    if coefs.shape[1] < n_cams:
        ctx.probs.append(Problem(cal_rel, "", f"{coefs.shape[1]} camera column(s), fewer than "
                                 f"the {n_cams} cameras in {rel}"))
        return
    cams = _get(ctx.meta, "instruments", "cameras") or {}
    heights = cams.get("image_height_px")
    flip = cams.get("image_origin") == "top_left"
    if flip and (not isinstance(heights, list) or len(heights) < n_cams):
        return  # reported at dataset.yaml level
    if flip and not all(isinstance(h, int | float) for h in heights[:n_cams]):
        return  # reported by the schema
    profile = ctx.profile()
    if _get(ctx.meta, "instruments", "cameras", "profile") is not None and profile is None:
        return  # a declared profile that is refused: reported under its own name
    if profile is not None and profile.n_cams < n_cams:
        ctx.probs.append(Problem(rel, "row 1", f"{n_cams} cameras but the camera profile "
                                 f"describes {profile.n_cams}"))
        return
    res_all = []
    xyz_by_role = {}
    uv_by_role = {}
    res_by_role = {}
    for role, a in present.items():
        uv = a.copy()
        if profile is not None:  # in the file's own image coordinates, before any flip
            uv, n_bad = undistort_px(profile, uv)
            if n_bad:
                ctx.probs.append(Problem(rel, "", f"point {roles[role]!r}: {n_bad} image "
                                         "point(s) cannot be undistorted with the camera "
                                         "profile (outside the region where its distortion "
                                         "model can be inverted): wrong profile?"))
                return
        if flip:
            uv[:, :, 1] = np.asarray(heights[:n_cams], float)[None, :] - uv[:, :, 1]
        uv_by_role[role] = uv
        xyz_by_role[role], res_by_role[role] = reconstruct(coefs[:, :n_cams], uv)
        res_all.append(res_by_role[role][np.isfinite(res_by_role[role])])
    res_all = np.concatenate(res_all) if res_all else np.empty(0)
    if res_all.size:
        med = float(np.median(res_all))
        swapped = _better_camera_order(coefs[:, :n_cams], list(uv_by_role.values()), med)
        if swapped is not None:
            order, med_sw = swapped
            ctx.probs.append(Problem(rel, "", f"camera order looks wrong: median DLT residual "
                                     f"{med:.3g} px as given, {med_sw:.3g} px with the cameras "
                                     f"in the order {order} of calibration {cal_rel} (columns "
                                     "of the xypts file swapped?)"))
            return
        if med > MAX_MEDIAN_RES_PX:
            ctx.probs.append(Problem(rel, "", f"median DLT residual {med:.3g} px exceeds "
                                     f"{MAX_MEDIAN_RES_PX:g} px: the tracks do not match "
                                     f"calibration {cal_rel} (wrong calibration file, camera "
                                     "order or image_origin?)"))
            return
        if profile is None:
            _check_distortion(ctx, rel, coefs[:, :n_cams], uv_by_role, res_by_role)
    _check_scale(ctx, rel, tr, xyz_by_role)


def _check_distortion(ctx: _Ctx, rel: str, coefs: np.ndarray,
                      uv_by_role: dict[str, np.ndarray],
                      res_by_role: dict[str, np.ndarray]) -> None:
    """Without a camera profile: a warning when the trial's DLT residuals grow with the
    distance from the image centre (:func:`~threep_analysis.io.profile.distortion_trend`)."""
    uv = np.concatenate(list(uv_by_role.values()), axis=0)
    res = np.concatenate([res_by_role[r] for r in uv_by_role])
    trend = distortion_trend(coefs, uv, res)
    if trend is None:
        return
    rho, inner, outer, n = trend
    ctx.probs.append(Problem(rel, "", f"DLT residual grows with the distance from the image "
                             f"centre (rank correlation {rho:.2f} over {n} point-frames; "
                             f"median {inner:.3g} px in the inner third, {outer:.3g} px in the "
                             "outer third): uncorrected lens distortion? Declare the cameras' "
                             "profile as instruments.cameras.profile", WARNING))


def _sibling(ctx: _Ctx, rel: str, kind: str) -> tuple[Path | None, str | None]:
    """The ``kind`` sibling of track ``rel`` through the resolver: ``(path, rel)``, or
    ``(None, ...)`` when absent or refused (a refusal is reported; the file is never opened
    nor quoted)."""
    sp, srel, why = resolve_sibling(ctx.root, rel, kind)
    if why:
        ctx.probs.append(Problem(srel or rel, "", f"sibling {kind} file: {why}"))
        return None, srel
    return sp, srel


def _check_offsets(ctx: _Ctx, rel: str, pts: dict[str, np.ndarray], kind: str,
                   n_frames: int) -> None:
    """The camera offsets file next to the track (DLTdv ``<prefix>offsets.csv``, Argus
    ``<prefix>-offsets.csv``), if any: :func:`~threep_analysis.io.offsets.scan_offsets`."""
    sp, srel = _sibling(ctx, rel, "offsets")
    if sp is None or srel is None:
        return
    if kind == "xypts":
        tracked = tracked_cameras(pts)
        n_cams = tracked.shape[1]
    else:
        count = _get(ctx.meta, "instruments", "cameras", "count")
        if not isinstance(count, int) or isinstance(count, bool):
            return
        n_cams, tracked = count, None
    _, issues = scan_offsets(sp, n_frames, n_cams, tracked)
    ctx.add(srel, issues)


SWAP_MIN_RES_PX = 1.0
"""Only a trial whose median DLT residual exceeds this is tested for a camera swap."""
SWAP_GAIN = 5.0
"""A camera order that lowers the median residual this many times is called the right one."""


def _better_camera_order(coefs: np.ndarray, uvs: list[np.ndarray],
                         med_px: float) -> tuple[list[int], float] | None:
    """A permutation of the cameras (1-based order) that fits the tracks ``SWAP_GAIN``x
    better than the given order, with its median residual (px); None if there is none.
    ``uvs``: the trial's image points per tracked point, (n, cameras, 2), already in the
    calibration's image convention (bottom-left origin).

    Tested only for 2-3 cameras and when the given order's median residual is above
    ``SWAP_MIN_RES_PX`` (a well-calibrated trial costs nothing). A swap on a nearly
    symmetric rig raises the residual only a few px, under the absolute limit; this
    relative test catches it."""
    from itertools import permutations

    n = coefs.shape[1]
    if med_px <= SWAP_MIN_RES_PX or not 2 <= n <= 3:
        return None
    best = None
    for perm in permutations(range(n)):
        if perm == tuple(range(n)):
            continue
        res_all = []
        for uv in uvs:
            # camera k of the file is calibrated by column perm[k]
            _, res = reconstruct(coefs[:, list(perm)], uv)
            res_all.append(res[np.isfinite(res)])
        r = np.concatenate(res_all)
        if r.size and (best is None or np.median(r) < best[1]):
            best = ([k + 1 for k in perm], float(np.median(r)))
    if best is not None and best[1] * SWAP_GAIN <= med_px and best[1] <= MAX_MEDIAN_RES_PX:
        return best
    return None


def _check_force(ctx: _Ctx, tr: TrialRow) -> None:
    rating = _get(ctx.meta, "instruments", "force_sensor", "rating_mN")
    rating = rating if isinstance(rating, int | float) else None
    rate = tr.rate_hz if np.isfinite(tr.rate_hz) and tr.rate_hz > 0 else None
    p, why = resolve_in(ctx.root, tr.file)
    if why or p is None:
        return  # reported at trials.csv
    df, issues = scan_force(p, rate_hz=rate, rating_mN=rating,
                            need_stage=tr.experiment == "claw_drag")
    ctx.add(tr.file, issues)
    if df is None:
        return
    t = df["time_s"].to_numpy()
    f = df["force_mN"].to_numpy()
    if tr.experiment in DRIVEN and tr.frequency_hz > 0 and rate:
        span = float(t[-1] - t[0]) + 1.0 / rate
        if span < 1.0 / tr.frequency_hz:
            ctx.probs.append(Problem(tr.file, "", f"trace spans {span:.4g} s, less than one "
                                     f"drive cycle at {tr.frequency_hz:g} Hz"))
    peak = float(np.max(np.abs(f)))
    if peak < MIN_FORCE_PEAK_MN:
        ctx.probs.append(Problem(tr.file, "column force_mN", f"largest |force| is {peak:.3g}; "
                                 f"claw forces are mN-scale (is the trace in N? convert to mN)"))
    elif np.percentile(f, 90) < 0:
        ctx.probs.append(Problem(tr.file, "column force_mN", "force is negative in more than 90 % "
                                 "of samples; positive = claws resisting backward drag "
                                 "(propulsive); is the sign flipped?"))
    speed = _get(ctx.meta, "instruments", "stage", "speed_mm_s")
    if tr.experiment == "claw_drag" and "stage_mm" in df and isinstance(speed, int | float) \
            and speed > 0 and t[-1] > t[0]:
        slope = abs(float(np.polyfit(t - t[0], df["stage_mm"].to_numpy(), 1)[0]))
        if abs(slope / speed - 1.0) > STAGE_SPEED_TOLERANCE:
            ctx.probs.append(Problem(tr.file, "column stage_mm", f"stage moves at {slope:.4g} "
                                     f"per s but instruments.stage.speed_mm_s is {speed:g} mm/s "
                                     "(stage_mm in other units?)"))


# --- entry point -------------------------------------------------------------------------

def validate_dataset(path: str | os.PathLike,
                     experiments: list[str] | tuple[str, ...] | None = None) -> list[Problem]:
    """Check a whole raw dataset folder and return every problem found (empty = valid).

    ``experiments`` (optional) restricts the data-file checks to the trials of those
    experiment types (dataset.yaml, trials.csv and calibrations are always checked in
    full); used by per-experiment workflow jobs.

    Never raises for bad data. Checks dataset.yaml (YAML syntax with line numbers,
    duplicate keys, JSON-Schema structure, units), trials.csv (columns, ids, experiment and
    setup names and combinations, numbers, frequency/amplitude/rate rules, file paths and
    kinds), and every data file (DLTdv headers and cells, point map, frame counts vs rate
    and drive frequency, calibration shape and residuals, force traces).
    """
    with _gc_paused():  # one Problem/TrialRow per row: the cyclic GC made big tables
        return _validate(Path(path), path, experiments)  # superlinear; nothing here cycles


@contextmanager
def _gc_paused() -> Iterator[None]:
    """Pause Python's cyclic garbage collector (reference counting still frees memory)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _draft_todos(meta: dict, trials_path: Path | None, trials_why: str | None) -> list[Problem]:
    """The ``TODO not filled`` problems of a draft (:func:`threep_analysis.io.draft.todo_problems`)."""
    from threep_analysis.io.draft import todo_problems

    return todo_problems(meta, None if trials_why else trials_path)


def _validate(root: Path, path: str | os.PathLike,
              experiments: list[str] | tuple[str, ...] | None) -> list[Problem]:
    probs: list[Problem] = []
    if not root.exists():
        return [Problem(str(path), "", "dataset folder not found")]
    if not root.is_dir():
        return [Problem(str(path), "", "not a folder (expected a dataset folder with "
                        "dataset.yaml and trials.csv)")]
    meta: dict | None = None
    yaml_path, yaml_why = dataset_file(root, "dataset.yaml")
    trials_path, trials_why = dataset_file(root, "trials.csv")
    if yaml_why or yaml_path is None:
        probs.append(Problem("dataset.yaml", "", f"{yaml_why}; not read"))
    elif not yaml_path.is_file():
        probs.append(Problem("dataset.yaml", "", _nr("", yaml_path) or
                             "missing (every dataset folder needs dataset.yaml)"))
    else:
        data, issues = load_yaml(yaml_path)
        probs += [Problem("dataset.yaml", i.location, i.message) for i in issues]
        if data is None and not issues:
            probs.append(Problem("dataset.yaml", "", "file is empty (expected the keys "
                                 "format_version, name, units, robot, instruments, points)"))
        elif data is not None and not isinstance(data, dict):
            probs.append(Problem("dataset.yaml", "top level", "must be a mapping of keys "
                                 f"(got {type(data).__name__})"))
        elif isinstance(data, dict) and (todo := _draft_todos(data, trials_path, trials_why)):
            return probs + todo  # a draft of `threep init`: its TODOs first, alone
        elif isinstance(data, dict):
            meta = data
            probs += _schema_problems(meta)
            probs += mass_problems(meta)
            cal = _get(meta, "instruments", "cameras", "calibration")
            if isinstance(cal, str):
                p, why = check_relpath(root, cal)
                if why:
                    probs.append(Problem("dataset.yaml", "key instruments.cameras.calibration",
                                         why))
                elif not p.is_file():
                    probs.append(Problem("dataset.yaml", "key instruments.cameras.calibration",
                                         _nr(f"calibration file {cal!r}", p)
                                         or f"calibration file {cal!r} not found"))
            prof = _get(meta, "instruments", "cameras", "profile")
            if isinstance(prof, str):
                p, why = check_relpath(root, prof)
                if why:
                    probs.append(Problem("dataset.yaml", "key instruments.cameras.profile", why))
                elif not p.is_file():
                    probs.append(Problem("dataset.yaml", "key instruments.cameras.profile",
                                         _nr(f"camera profile file {prof!r}", p)
                                         or f"camera profile file {prof!r} not found"))
    if trials_why or trials_path is None:
        probs.append(Problem("trials.csv", "", f"{trials_why}; not read"))
        return probs
    if not trials_path.is_file():
        probs.append(Problem("trials.csv", "", _nr("", trials_path) or
                             "missing (every dataset folder needs trials.csv)"))
        return probs
    rows = _check_trials(root, probs, trials_path)
    if meta is None:
        return probs
    _check_meta_against_trials(root, meta, rows, probs)
    ctx = _Ctx(root, meta, probs)
    cal = _get(meta, "instruments", "cameras", "calibration")
    if isinstance(cal, str) and isinstance(_get(meta, "instruments", "cameras"), dict):
        ctx.calibration(cal)
    ctx.profile()
    for tr in rows:
        if not tr.usable or (experiments is not None and tr.experiment not in experiments):
            continue
        try:
            if tr.experiment in FORCE:
                _check_force(ctx, tr)
            else:
                _check_track(ctx, tr)
        except (OSError, UnicodeDecodeError) as exc:  # unreadable file: report, don't crash
            probs.append(Problem(tr.file, "", f"cannot read file ({exc})"))
    _report_strokes(ctx)
    return probs
