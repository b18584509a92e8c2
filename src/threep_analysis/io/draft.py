"""Draft a dataset from a folder of exports: the engine of ``threep init``.

:func:`draft_dataset` walks a folder of DLTdv / Argus tracking exports, DLT calibrations
and force traces, recognises each file by its name and header (only the header row is
read, through :func:`threep_analysis.io._table.read_header`; force traces also give their
first samples to measure the sampling rate), and returns a :class:`Draft`: the text of a
``dataset.yaml`` with a comment on every value and the text of a ``trials.csv`` with one
row per trial file. What the files cannot tell (robot geometry, instruments, which point
is which role, the experiment of an ambiguous file, drive frequency, amplitude, frame
rate) is written as ``TODO``; what is guessed from file names (``f050`` = 50 Hz, ``loc``
= locomotion, ...) is written and marked as a guess (a YAML comment, or the trial's
``notes`` cell). :func:`write_draft` writes both files atomically.

:func:`todo_problems` is the other half: ``threep validate`` calls it first, and a draft
with a ``TODO`` left gets one ``TODO not filled`` problem per value instead of the
schema's messages about them (docs/data-format.md, "Starting a dataset: threep init").

Every file is opened through the one resolver (:mod:`threep_analysis.io.paths`); a file
that resolves outside the folder (a symlink) is skipped unread.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from threep_analysis.io._table import parse_number, read_header
from threep_analysis.io.errors import DataError
from threep_analysis.io.paths import DATASET_FILES, dataset_file, resolve_in

TODO = "TODO"
"""The value of everything the draft could not infer (in dataset.yaml and trials.csv)."""
TODO_RE = re.compile(r"^TODO(?![A-Za-z0-9_])")
"""A value still to be filled: ``TODO`` alone or followed by a hint (``TODO: tunnel or free``)."""
MAX_SCAN_ENTRIES = 100_000
"""Most folder entries (files and folders) :func:`draft_dataset` looks at: a folder of
one dataset has far fewer; more means the wrong folder was given (a home folder)."""
MAX_SCAN_DEPTH = 12
"""Sub-folders deeper than this below the dataset folder are not looked into."""
FORCE_RATE_BYTES = 1 << 20
"""Bytes of a force trace read to measure its sampling rate (the first ~20 000 samples)."""
FORCE_RATE_ROWS = 10_000
"""Most samples of a force trace used to measure its sampling rate (median interval)."""
DOC = "docs/data-format.md"

_XYZ_RE = re.compile(r"^(?P<name>.+)_(?P<axis>[XYZxyz])$")
_XY_RE = re.compile(r"^(?P<name>.+?)_cam_?(?P<cam>[0-9]+)_(?P<axis>[XYUVxyuv])$")
_KIND_RE = re.compile(r"^(?P<prefix>.*?)(?P<kind>xyzpts|xypts|xyzres)\.csv$",
                      re.IGNORECASE | re.DOTALL)
_PLAIN_YAML = re.compile(r"^[A-Za-z_][A-Za-z0-9_./-]*$")
_YAML_WORDS = {"y", "n", "yes", "no", "on", "off", "true", "false", "null", "todo"}

# name tokens -> experiment / setup (a lab's naming; every use is marked as a guess)
_EXPERIMENT_TOKENS = {
    "loc": "locomotion", "locomotion": "locomotion", "walk": "locomotion",
    "stop": "stopping", "stopping": "stopping",
    "bench": "transmission_bench", "sweep": "transmission_sweep",
    "drag": "claw_drag", "pull": "claw_self_pull", "selfpull": "claw_self_pull",
}
_SETUP_TOKENS = ("tunnel", "free", "bench", "stage")
_FREQ_RES = (re.compile(r"^f([0-9]+(?:[.p][0-9]+)?)$"),
             re.compile(r"^([0-9]+(?:[.p][0-9]+)?)hz$"))
_AMP_RE = re.compile(r"^a([0-9]{3})$")
_RATE_RES = (re.compile(r"^([0-9]+)fps$"), re.compile(r"^fps([0-9]+)$"))

# what to write for each value the draft leaves as TODO (comment and validate message)
ROBOT_HELP = {
    "mass_mg": "the robot's total mass in mg",
    "body_length_mm": "the robot's body length in mm",
    "link_length_mm": "the transmission link length L in mm (eqs. 1-3)",
    "alpha0_deg": "the initial link angle in degrees",
    "input_amplitude_um": "the actuator's input amplitude at full drive (amplitude 1) in µm",
}
INSTRUMENT_HELP = {
    "cameras.count": "the number of synchronised cameras (columns of the calibration)",
    "cameras.calibration": "the DLT coefficient file (11 rows, one column per camera), "
                           "relative to this folder",
    "bench_camera.mm_per_px": "the bench camera's planar scale in mm per pixel (from a "
                              "ruler or a target of known size in its image)",
    "force_sensor.rating_mN": "the force sensor's rated range in mN (samples beyond "
                              "+-rating are refused as an overload)",
    "stage.speed_mm_s": "the stage's set speed in mm/s (from its controller); optional: "
                        "delete the stage section if it is not known",
}
ROLE_HELP = {
    "body": "the point on the robot's body",
    "claw_front": "the leading claw pair",
    "claw_rear": "the trailing claw pair",
    "input": "the actuator tip (moves along image x)",
    "output": "the transmission output (moves along image y)",
    "output_front": "the front transmission output",
    "output_rear": "the rear transmission output",
}
COLUMN_HELP = {
    "experiment": "the experiment of the trial (one of locomotion, claw_drag, "
                  "claw_self_pull, stopping, transmission_bench, transmission_sweep)",
    "setup": "the setup (tunnel, free, bench or stage; which ones each experiment allows "
             "is in the table of file kinds)",
    "frequency_hz": "the drive frequency in Hz (> 0); empty for claw_drag and stopping",
    "amplitude": "the drive amplitude as a fraction of full drive, in [0, 1]; empty for "
                 "claw_drag and stopping",
    "rate_hz": "the camera frame rate (tracks) or sampling rate (force) in Hz",
}


# --- what a file is ---------------------------------------------------------------------


@dataclass
class Found:
    """One recognised file: ``kind`` (xyzpts, xypts, xyzres, calibration, force, offsets),
    ``flavour`` (DLTdv or Argus), point names, camera count, force columns."""

    rel: str
    kind: str
    flavour: str = "DLTdv"
    points: list[str] = field(default_factory=list)
    cameras: int = 0
    stage: bool = False
    rate_hz: float | None = None
    rate_why: str = ""


def _points_xyz(cols: list[str]) -> tuple[list[str], bool]:
    """Point names of an xyzpts header with all three axes, and whether the axis letters
    are lower case (Argus writes ``Track 1_x``, DLTdv ``pt1_X``)."""
    axes: dict[str, set[str]] = {}
    lower = True
    for c in cols:
        m = _XYZ_RE.match(c)
        if m:
            axes.setdefault(m.group("name"), set()).add(m.group("axis").upper())
            lower &= m.group("axis").islower()
    return [n for n, a in axes.items() if a == {"X", "Y", "Z"}], lower and bool(axes)


def _points_xy(cols: list[str]) -> tuple[list[str], int, bool]:
    """Point names, camera count (highest ``camN``) and Argus flavour (``_cam_1_x``) of
    an xypts header."""
    names: dict[str, None] = {}
    cams = 0
    argus = False
    for c in cols:
        m = _XY_RE.match(c)
        if m:
            names.setdefault(m.group("name"), None)
            cams = max(cams, int(m.group("cam")[:3]))
            argus |= "_cam_" in c
    return list(names), cams, argus


def _measure_rate(path: Path, cols: list[str]) -> tuple[float | None, str]:
    """Sampling rate of a force trace from the median interval of its first samples
    (:data:`FORCE_RATE_BYTES`, :data:`FORCE_RATE_ROWS`), or ``(None, why)``."""
    j = cols.index("time_s")
    try:
        with open(path, "rb") as fh:
            head = fh.read(FORCE_RATE_BYTES)
    except OSError as exc:
        return None, f"cannot read it ({exc.strerror or type(exc).__name__})"
    lines = head.decode("utf-8", errors="replace").splitlines()[1:]
    if len(head) == FORCE_RATE_BYTES and lines:
        lines = lines[:-1]  # the last line may be cut
    times = []
    for line in lines[:FORCE_RATE_ROWS]:
        cells = line.split(",")
        v, why = parse_number(cells[j]) if j < len(cells) else (None, "short row")
        if why or v is None or not np.isfinite(v):
            break
        times.append(v)
    if len(times) < 2:
        return None, "fewer than two readable time_s values at its start"
    dt = float(np.median(np.diff(np.asarray(times))))
    if not dt > 0:
        return None, "time_s does not increase at its start"
    return float(f"{1.0 / dt:.6g}"), ""


def sniff(path: Path, rel: str) -> tuple[Found | None, str]:
    """Recognise one CSV file by its name and header: ``(Found, "")``, or ``(None, why)``
    (``why`` empty when the file is simply not a data file of the contract)."""
    name = rel.rsplit("/", 1)[-1]
    low = name.lower()
    if low.endswith("dltcoefs.csv") or low.endswith("dlt-coefficients.csv"):
        from threep_analysis.io.dlt import scan_coefs

        coefs, issues = scan_coefs(path)
        if coefs is None:
            return None, "a DLT coefficient file that cannot be read: " + (
                issues[0].message if issues else "unreadable")
        return Found(rel, "calibration", "Argus" if low.endswith("-coefficients.csv")
                     else "DLTdv", cameras=coefs.shape[1]), ""
    if low.endswith("offsets.csv"):
        return Found(rel, "offsets", "Argus" if low.endswith("-offsets.csv") else "DLTdv"), ""
    cols, issues = read_header(path)
    if cols is None:
        return None, issues[0].message if issues else "unreadable header"
    while cols and cols[-1] == "":
        cols = cols[:-1]  # a trailing comma
    m = _KIND_RE.match(name)
    if m:
        kind = m.group("kind").lower()
        if kind == "xyzpts":
            pts, lower = _points_xyz(cols)
            if not pts:
                return None, "named like a DLTdv xyzpts file but no <point>_X,_Y,_Z columns"
            return Found(rel, kind, "Argus" if lower else "DLTdv", points=pts), ""
        if kind == "xypts":
            pts, cams, argus = _points_xy(cols)
            if not pts:
                return None, "named like a DLTdv xypts file but no <point>_cam<N>_X,_Y columns"
            return Found(rel, kind, "Argus" if argus else "DLTdv", points=pts, cameras=cams), ""
        return Found(rel, kind), ""
    if cols[:2] == ["time_s", "force_mN"] and set(cols[2:]) <= {"stage_mm"}:
        f = Found(rel, "force", "", stage="stage_mm" in cols)
        f.rate_hz, f.rate_why = _measure_rate(path, cols)
        return f, ""
    return None, ""


# --- walking the folder -----------------------------------------------------------------


def _walk(root: Path) -> tuple[list[str], list[str]]:
    """Dataset-relative paths of the CSV files under ``root`` (sorted; hidden files and
    folders, symlinked folders and the dataset's own dataset.yaml/trials.csv skipped) and
    notes on what was not looked into."""
    notes: list[str] = []
    out: list[str] = []
    seen = 0
    top = os.fspath(root)
    for folder, dirs, files in os.walk(top, followlinks=False):
        rel_dir = os.path.relpath(folder, top)
        rel_dir = "" if rel_dir == "." else rel_dir.replace(os.sep, "/") + "/"
        depth = rel_dir.count("/")
        keep = []
        for d in sorted(dirs):
            if d.startswith("."):
                continue
            if os.path.islink(os.path.join(folder, d)):
                notes.append(f"{rel_dir}{d}/: a symlinked folder, not followed")
            elif depth >= MAX_SCAN_DEPTH:
                notes.append(f"{rel_dir}{d}/: deeper than {MAX_SCAN_DEPTH} folders, not "
                             "looked into")
            else:
                keep.append(d)
        dirs[:] = keep
        seen += len(dirs) + len(files)
        if seen > MAX_SCAN_ENTRIES:
            raise DataError(f"{root}: more than {MAX_SCAN_ENTRIES} files and folders; give "
                            "the folder of one dataset (its exports and calibration)")
        for f in sorted(files):
            rel = rel_dir + f
            if f.startswith(".") or rel in DATASET_FILES:
                continue
            try:
                rel.encode("utf-8")
            except UnicodeEncodeError:  # an undecodable name: it cannot go into trials.csv
                shown = os.fsencode(rel).decode("utf-8", "backslashreplace")
                notes.append(f"{shown}: skipped: the name is not UTF-8; rename the file")
                continue
            if f.lower().endswith(".csv"):
                out.append(rel)
            elif f.lower().endswith(".tsv"):
                notes.append(f"{rel}: a .tsv file (Argus' sparse export?) is not read; save "
                             "the tracks as CSV")
    return out, notes


# --- guesses from names -----------------------------------------------------------------


def _tokens(rel: str) -> list[str]:
    """Lower-case words of a path: folders and file stem split at ``_ - . /`` and spaces,
    with the DLTdv kind suffix removed."""
    stem = _prefix(rel)
    stem = stem[:-4] if stem == rel else stem  # not a DLTdv name: drop ".csv"
    return [t for t in re.split(r"[_\-./\s]+", stem.lower()) if t]


def _number(text: str) -> float:
    return float(text.replace("p", "."))


def _name_guesses(rel: str) -> dict[str, tuple[Any, str]]:
    """What a file's path suggests: key -> (value, the token it came from)."""
    out: dict[str, tuple[Any, str]] = {}
    for t in _tokens(rel):
        if t in _EXPERIMENT_TOKENS:
            out.setdefault("experiment", (_EXPERIMENT_TOKENS[t], t))
        if t in _SETUP_TOKENS:
            out.setdefault("setup", (t, t))
        for r in _FREQ_RES:
            m = r.match(t)
            if m and _number(m.group(1)) > 0:
                out.setdefault("frequency_hz", (_number(m.group(1)), t))
        m = _AMP_RE.match(t)
        if m and int(m.group(1)) <= 100:
            out.setdefault("amplitude", (int(m.group(1)) / 100.0, t))
        for r in _RATE_RES:
            m = r.match(t)
            if m and int(m.group(1)) > 0:
                out.setdefault("rate_hz", (float(m.group(1)), t))
    return out


# --- the draft ----------------------------------------------------------------------------


@dataclass
class Trial:
    """One row of the drafted trials.csv (cells as text; TODO cells start with TODO)."""

    trial: str
    experiment: str
    setup: str
    frequency_hz: str
    amplitude: str
    rate_hz: str
    file: str
    notes: str
    candidates: tuple[str, ...] = ()
    points: tuple[str, ...] = ()


@dataclass
class Draft:
    """The drafted ``dataset.yaml`` / ``trials.csv`` texts, what was found, and notes."""

    yaml_text: str
    trials_text: str
    trials: list[Trial]
    found: list[Found]
    notes: list[str]
    n_todo: int

    def summary(self) -> str:
        """One line: how many files of each kind were recognised."""
        counts: dict[str, int] = {}
        for f in self.found:
            key = f"{f.flavour} {f.kind}" if f.kind != "force" else "force trace"
            counts[key] = counts.get(key, 0) + 1
        parts = ", ".join(f"{k} {n}" for k, n in sorted(counts.items()))
        n = len(self.trials)
        return f"{n} trial{'s' if n != 1 else ''} from {len(self.found)} files ({parts})"


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def _prefix(rel: str) -> str:
    """``rel`` without its DLTdv kind suffix (``tracks/loc1xyzpts.csv`` -> ``tracks/loc1``)."""
    m = _KIND_RE.match(rel)
    return m.group("prefix") if m else rel


def _trial_row(f: Found) -> Trial:
    """The trials.csv row of trial file ``f``."""
    from threep_analysis.io.validate import ALLOWED_SETUPS, DRIVEN, FILE_KINDS

    kind = f.kind
    g = _name_guesses(f.rel)
    guessed: list[str] = []
    # which experiments the file's kind allows (docs/data-format.md, file kinds table)
    if kind == "force":
        cands = ("claw_drag", "claw_self_pull") if f.stage else ("claw_self_pull",)
    elif kind == "xypts" and f.cameras == 1:
        cands = ("transmission_bench", "transmission_sweep")
    else:
        cands = tuple(e for e, kinds in FILE_KINDS.items() if kind in kinds
                      and e not in ("transmission_bench",)
                      and not (e == "transmission_sweep" and kind == "xypts"))
    experiment = ""
    if "experiment" in g and g["experiment"][0] in cands:
        experiment = g["experiment"][0]
        guessed.append(f"experiment {experiment} from {g['experiment'][1]!r}")
    elif len(cands) == 1:
        experiment = cands[0]  # the only experiment this kind of file can be
    elif kind == "force" and f.stage:
        experiment = "claw_drag"
        guessed.append("experiment claw_drag because the trace has stage_mm")
    order = ("tunnel", "free", "bench", "stage")
    opts = sorted({s for e in ([experiment] if experiment else cands) for s in ALLOWED_SETUPS[e]},
                  key=order.index)
    setup = ""
    if len(opts) == 1:
        setup = opts[0]  # the only setup these experiments allow
    elif "setup" in g and g["setup"][0] in opts:
        setup = g["setup"][0]
        guessed.append(f"setup {setup} from {g['setup'][1]!r}")
    cells: dict[str, str] = {}
    driven = experiment in DRIVEN if experiment else None
    for key in ("frequency_hz", "amplitude"):
        if driven is False:
            cells[key] = ""
        elif key in g:
            cells[key] = _fmt(g[key][0])
            guessed.append(f"{key} {cells[key]} from {g[key][1]!r}")
        else:
            cells[key] = TODO
    if kind == "force" and f.rate_hz is not None:
        cells["rate_hz"] = _fmt(f.rate_hz)
        guessed.append("rate_hz measured from time_s (median interval of the first samples)")
    elif "rate_hz" in g:
        cells["rate_hz"] = _fmt(g["rate_hz"][0])
        guessed.append(f"rate_hz {cells['rate_hz']} from {g['rate_hz'][1]!r}")
    else:
        cells["rate_hz"] = TODO
    exp_cell = experiment or f"{TODO}: {' or '.join(cands)}"
    setup_cell = setup or f"{TODO}: {' or '.join(opts)}"
    name = f.rel.rsplit("/", 1)[-1]
    stem = _prefix(name) if _prefix(name) != name else name[:-4]
    tid = re.sub(r"[^A-Za-z0-9_-]+", "_", stem).strip("_-") or "trial"
    note = ""
    if guessed:
        note = "threep init guessed " + "; ".join(guessed) + ": check, then clear this note"
    if kind == "force" and f.rate_hz is None and f.rate_why:
        note = (note + "; " if note else "") + f"rate_hz not measured: {f.rate_why}"
    return Trial(tid, exp_cell, setup_cell, cells["frequency_hz"], cells["amplitude"],
                 cells["rate_hz"], f.rel, note, cands if not experiment else (experiment,),
                 tuple(f.points))


def _unique_ids(trials: list[Trial]) -> None:
    seen: set[str] = set()
    for t in trials:
        base, k = t.trial, 1
        while t.trial in seen:
            k += 1
            t.trial = f"{base}_{k}"
        seen.add(t.trial)


def _scalar(v: Any) -> str:
    """A YAML scalar for ``v``: plain when safe, else double-quoted by PyYAML's emitter
    (escapes for anything unprintable, so it reads back as ``v``)."""
    if isinstance(v, dict) and not v:
        return "{}"
    if isinstance(v, bool) or v is None:
        return json.dumps(v)
    if isinstance(v, int | float):
        return _fmt(v) if isinstance(v, float) else str(v)
    s = str(v)
    if s == TODO:
        return TODO
    if _PLAIN_YAML.match(s) and s.lower() not in _YAML_WORDS and not re.match(
            r"^[0-9._-]", s):
        return s
    import yaml

    return yaml.safe_dump(s, default_style='"', allow_unicode=True, width=1 << 30).rstrip("\n")


def _printable(text: str) -> str:
    """``text`` with control characters (a newline in a file name) replaced by ``?``, so a
    comment stays one comment line."""
    return re.sub(r"[\x00-\x1f\x7f]", "?", text)


class _Yaml:
    """Lines of a commented YAML document (value and comment per key)."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def comment(self, text: str, indent: int = 0) -> None:
        self.lines.append(" " * indent + "# " + _printable(text))

    def key(self, key: str, indent: int, value: Any = None, note: str = "") -> None:
        head = " " * indent + f"{key}:" + ("" if value is None else f" {_scalar(value)}")
        if note and max(len(head) + 2, 34) + len(note) > 100:
            self.comment(note, indent)  # a long comment goes on its own line, above
        elif note:
            head = head.ljust(max(len(head) + 2, 34)) + "# " + _printable(note)
        self.lines.append(head)

    def text(self) -> str:
        return "\n".join(self.lines) + "\n"


def _range(*keys: str) -> str:
    """The physical range of a dataset.yaml key as the schema states it (one place)."""
    from threep_analysis.io.validate import _range_text, dataset_schema

    s: Any = dataset_schema()
    for k in keys:
        s = s["properties"][k]
    return _range_text(s)


def _yaml(name: str, found: list[Found], trials: list[Trial]) -> tuple[str, dict, int]:
    """The commented dataset.yaml text, the mapping it holds (to check the text), and the
    number of TODO values in it."""
    from threep_analysis.io.validate import BENCH, FORCE, ROLES, TRACKED

    y = _Yaml()
    meta: dict[str, Any] = {}
    todo = 0
    sect = f'{DOC}, "dataset.yaml"'
    y.comment("Draft written by `threep init` from the files in this folder. Replace every")
    y.comment("TODO with the value its comment asks for, check every value marked")
    y.comment("'guessed', then run `threep validate` on this folder. The contract is")
    y.comment(f'{DOC}; this draft is explained in its section "Starting a dataset: threep init".')
    kinds = sorted({f"{f.flavour} {f.kind}" if f.kind != "force" else "force traces"
                    for f in found})
    y.comment("Recognised: " + ", ".join(kinds) + ".")
    argus = any(f.flavour == "Argus" for f in found)
    y.key("format_version", 0, 1)
    y.key("name", 0, name, "free text (the folder's name)")
    meta["format_version"], meta["name"] = 1, name
    y.key("units", 0, None, "the units the pipeline reads: convert data in other units")
    meta["units"] = {"length": "mm", "time": "s", "force": "mN", "mass": "mg"}
    y.key("length", 2, "mm", "tracks and calibration in mm" + (
        " (Argus and easyWand calibrations are often in metres: check)" if argus else ""))
    for k in ("time", "force", "mass"):
        y.key(k, 2, meta["units"][k])
    y.key("robot", 0, None, f"the robot's constants ({sect})")
    meta["robot"] = {}
    for k, text in ROBOT_HELP.items():
        y.key(k, 2, TODO, f"{text}, in {_range('robot', k)}")
        meta["robot"][k] = TODO
        todo += 1
    inst: dict[str, Any] = {}
    body = _Yaml()
    cals = [f for f in found if f.kind == "calibration"]
    xy = [f for f in found if f.kind == "xypts" and f.cameras > 1]
    xy_cams = max((f.cameras for f in xy), default=0)
    if cals or xy:
        cams: dict[str, Any] = {}
        inst["cameras"] = cams
        body.key("cameras", 2, None, "the synchronised cameras of the 3-D tracks")
        counts = sorted({f.cameras for f in cals})
        if len(counts) == 1 or not cals:
            cams["count"] = counts[0] if cals else xy_cams
            note = (f"the columns of {cals[0].rel}" if len(cals) == 1 else
                    "the columns of every calibration found" if cals else
                    "the highest camera number in the xypts headers")
            if cals and xy_cams and xy_cams != counts[0]:
                note += f" (check: the xypts files name up to {xy_cams} cameras)"
            body.key("count", 4, cams["count"], note)
        else:
            cams["count"] = TODO
            todo += 1
            body.key("count", 4, TODO, INSTRUMENT_HELP["cameras.count"] + " ("
                     + ", ".join(f"{f.rel}: {f.cameras}" for f in cals) + ")")
        if len(cals) == 1:
            cams["calibration"] = cals[0].rel
            body.key("calibration", 4, cals[0].rel, "the only DLT coefficient file found")
        else:
            cams["calibration"] = TODO
            todo += 1
            where = ("one of " + ", ".join(f.rel for f in cals) + "; a trial can name "
                     "another in trials.csv's calibration column") if cals else \
                "no readable DLT coefficient file was found (see the notes threep init " \
                "printed): copy it into this folder"
            body.comment(f"calibration: {INSTRUMENT_HELP['cameras.calibration']}; {where}", 4)
            body.key("calibration", 4, TODO)
        cams["image_origin"] = "bottom_left"
        body.key("image_origin", 4, "bottom_left", ("Argus'" if argus else "DLTdv's")
                 + " convention; top_left (and image_height_px) if y was measured downwards")
    exps = {e for t in trials for e in t.candidates}
    sections = [("bench_camera", "mm_per_px",
                 any(t.file.lower().endswith("xypts.csv") and
                     set(t.candidates) & BENCH for t in trials)),
                ("force_sensor", "rating_mN", bool(exps & FORCE)),
                ("stage", "speed_mm_s", "claw_drag" in exps)]
    for sec, key, used in sections:
        if not used:
            continue
        inst[sec] = {key: TODO}
        todo += 1
        body.key(sec, 2)
        help_ = INSTRUMENT_HELP[f"{sec}.{key}"]
        body.key(key, 4, TODO, f"{help_.split(';')[0]}, in {_range('instruments', sec, key)}")
        if ";" in help_:
            body.comment(help_.split("; ", 1)[1], 4)
    meta["instruments"] = inst
    y.key("instruments", 0, None if inst else {}, f"only the sections the trials use ({sect})")
    y.lines += body.lines
    points: dict[str, Any] = {}
    body = _Yaml()
    for exp in TRACKED:
        ts = [t for t in trials if exp in t.candidates]
        if not ts:
            continue
        names = ", ".join(_scalar(n) for n in dict.fromkeys(p for t in ts for p in t.points))
        sure = all(t.candidates == (exp,) for t in ts)
        body.key(exp, 2, None, f"point names in its files: {names}"
                 + ("" if sure else f"; delete this section if no trial is {exp}"))
        points[exp] = {}
        found_names = {p for t in ts for p in t.points}
        for role in ROLES[exp]:
            if role in found_names:
                points[exp][role] = role
                body.key(role, 4, role, f"{ROLE_HELP[role]}: matched by name (guessed; check)")
            else:
                points[exp][role] = TODO
                todo += 1
                body.key(role, 4, TODO, f"{ROLE_HELP[role]}: one of {names}")
    y.key("points", 0, None if points else {}, "point map: role -> point name in the track files")
    y.lines += body.lines
    meta["points"] = points
    return y.text(), meta, todo


def draft_dataset(root: str | os.PathLike, name: str | None = None) -> Draft:
    """Recognise the files under ``root`` and draft its dataset.yaml and trials.csv.

    Raises :class:`DataError` when ``root`` holds no recognisable trial file (DLTdv or
    Argus ``xyzpts`` / ``xypts``, force trace), naming what it looked for."""
    import yaml

    root = Path(root)
    rels, notes = _walk(root)
    found: list[Found] = []
    skipped = 0
    for rel in rels:
        p, why = resolve_in(root, rel)
        if why or p is None:
            notes.append(f"{rel}: skipped: {why}")
            continue
        f, why = sniff(p, rel)
        if f is None:
            skipped += 1
            if why:
                notes.append(f"{rel}: skipped: {why}")
            continue
        found.append(f)
    tracks = {(_prefix(f.rel), f.kind) for f in found}
    trials: list[Trial] = []
    for f in found:
        if f.kind == "force":
            trials.append(_trial_row(f))
        elif f.kind == "xyzpts" or (f.kind == "xypts"
                                    and (_prefix(f.rel), "xyzpts") not in tracks):
            trials.append(_trial_row(f))  # an xypts beside an xyzpts is its camera columns
        elif f.kind == "offsets":
            notes.append(f"{f.rel}: a camera offsets file; the pipeline does not read "
                         "offsets: check that every camera's offset is 0")
    if not trials:
        what = ("no DLTdv or Argus track file (<prefix>xyzpts.csv, <prefix>xypts.csv, "
                "Argus -xyzpts.csv / -xypts.csv) and no force trace (CSV with header "
                "time_s,force_mN[,stage_mm])")
        seen = f"{len(rels)} CSV file(s) looked at" if rels else "no CSV file in it"
        if notes:
            seen += "; " + "; ".join(notes[:3]) + ("; ..." if len(notes) > 3 else "")
        raise DataError(f"{root}: {what} found ({seen}); point threep init at the folder "
                        f"that holds the exports (see {DOC}, \"Starting a dataset: threep init\")")
    if skipped:
        notes.append(f"{skipped} other CSV file(s) are not DLTdv, Argus or force-trace "
                     "files and were left out")
    _unique_ids(trials)
    dataset_name = (name or root.resolve().name or "dataset")[:200]
    yaml_text, meta, todo = _yaml(dataset_name, found, trials)
    if yaml.safe_load(yaml_text) != meta:  # the text must hold what was drafted
        raise RuntimeError("threep init drafted a dataset.yaml that does not read back")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["trial", "experiment", "setup", "frequency_hz", "amplitude", "rate_hz",
                "file", "notes"])
    for t in trials:
        w.writerow([t.trial, t.experiment, t.setup, t.frequency_hz, t.amplitude, t.rate_hz,
                    t.file, t.notes])
        todo += sum(TODO_RE.match(c) is not None for c in (
            t.experiment, t.setup, t.frequency_hz, t.amplitude, t.rate_hz))
    return Draft(yaml_text, buf.getvalue(), trials, found, notes, todo)


def existing_outputs(root: str | os.PathLike) -> list[str]:
    """The files ``threep init`` would overwrite (dataset.yaml, trials.csv that exist)."""
    out = []
    for name in DATASET_FILES:
        p, why = dataset_file(root, name)
        if why or (p is not None and p.exists()):
            out.append(f"{Path(root) / name} exists")
    return out


def write_draft(root: str | os.PathLike, draft: Draft) -> list[Path]:
    """Write the draft's dataset.yaml and trials.csv atomically (both files are complete
    before either is renamed into place); returns the paths written."""
    from threep_analysis.atomic import atomic_path

    paths = []
    for name in DATASET_FILES:
        p, why = dataset_file(root, name)
        if why or p is None:
            raise DataError(f"{Path(root) / name}: {why}; not written")
        paths.append(p)
    with atomic_path(paths[0]) as tmp_yaml, atomic_path(paths[1]) as tmp_trials:
        tmp_yaml.write_text(draft.yaml_text, encoding="utf-8")
        tmp_trials.write_text(draft.trials_text, encoding="utf-8")
    return [Path(root) / n for n in DATASET_FILES]


# --- TODOs left in a dataset ----------------------------------------------------------------


def _help_of(key: tuple[str, ...]) -> str:
    if key[:1] == ("robot",) and len(key) == 2 and key[1] in ROBOT_HELP:
        return f"{ROBOT_HELP[key[1]]}, in {_range(*key)}"
    if key[:1] == ("instruments",) and ".".join(key[1:]) in INSTRUMENT_HELP:
        text = INSTRUMENT_HELP[".".join(key[1:])]
        if key[-1] in ("mm_per_px", "rating_mN", "speed_mm_s"):
            first, _, rest = text.partition("; ")
            text = f"{first}, in {_range(*key)}" + (f"; {rest}" if rest else "")
        return text
    if key[:1] == ("points",) and len(key) == 3 and key[2] in ROLE_HELP:
        return (f"which point of the {key[1]} track files is {ROLE_HELP[key[2]]}; delete "
                f"the points.{key[1]} section if the dataset has no {key[1]} trials")
    return "the value this key asks for"


def _yaml_todos(node: Any, key: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], str]]:
    if isinstance(node, dict):
        return [x for k, v in node.items() for x in _yaml_todos(v, (*key, str(k)))]
    if isinstance(node, list):
        return [x for i, v in enumerate(node) for x in _yaml_todos(v, (*key, str(i)))]
    return [(key, node)] if isinstance(node, str) and TODO_RE.match(node) else []


def _has_todo_bytes(path: Path) -> bool:
    """Whether ``TODO`` occurs in the file (read in 1 MiB chunks, stopping at a hit)."""
    tail = b""
    with open(path, "rb") as fh:
        while chunk := fh.read(1 << 20):
            if b"TODO" in tail + chunk:
                return True
            tail = chunk[-3:]
    return False


def todo_problems(meta: Any, trials_path: Path | None) -> list:
    """``TODO not filled`` problems of a dataset still holding TODOs (see :data:`TODO_RE`)
    in dataset.yaml (``meta``, the loaded mapping) or in the contract columns of
    trials.csv (``notes`` is free text and not looked at); empty when there is none.
    :func:`threep_analysis.io.validate.validate_dataset` reports only these while any is
    left, so a draft gets one line per value to fill, not the schema's messages."""
    from threep_analysis.io.validate import (
        MAX_TRIALS_BYTES,
        OPTIONAL_COLUMNS,
        REQUIRED_COLUMNS,
        Problem,
        read_trials_raw,
    )

    probs = [Problem("dataset.yaml", f"key {'.'.join(k)}", f"TODO not filled: write "
                     f"{_help_of(k)} ({DOC}, \"dataset.yaml\")")
             for k, _v in _yaml_todos(meta)]
    try:
        has = trials_path is not None and trials_path.is_file() and \
            trials_path.stat().st_size <= MAX_TRIALS_BYTES and _has_todo_bytes(trials_path)
    except OSError:
        has = False  # unreadable: the trials.csv checks say so
    if has:
        df, _issues = read_trials_raw(trials_path)
        if df is not None:
            cols = [c for c in df.columns
                    if c in REQUIRED_COLUMNS + OPTIONAL_COLUMNS and c != "notes"]
            hits = sorted((int(i), k) for k, c in enumerate(cols)
                          for i in np.flatnonzero(df[c].str.match(TODO_RE.pattern).to_numpy()))
            for i, k in hits:
                what = COLUMN_HELP.get(cols[k], "the value this column asks for")
                probs.append(Problem("trials.csv", f"row {i + 2}, column {cols[k]}",
                                     f"TODO not filled: write {what} ({DOC}, \"trials.csv\")"))
    if probs:
        n = len(probs)
        probs.append(Problem("", "", f"{n} TODO{'s' if n != 1 else ''} not filled: this "
                             "dataset is a draft (threep init); fill every TODO, then run "
                             "threep validate again for the checks of the data files "
                             f"({DOC}, \"Starting a dataset: threep init\")"))
    return probs
