"""Tests of the rerun recordings: read them back and check entities, rows, colours, properties."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest
from viewer_helpers import make_synthetic_trial

from threep_analysis.io.errors import DataError
from threep_analysis.viewer import _analytics
from threep_analysis.viewer.batch import select_trials, write_recordings
from threep_analysis.viewer.recording import (
    CLAW_STATE_COLORS,
    CLAWS,
    ROLES,
    build_recording,
    recording_id_for,
)

rrchunk = pytest.importorskip("rerun.chunk")

PER_FRAME = (
    [f"/world/{r}" for r in ROLES]
    + [f"/world/trail/{r}" for r in ROLES]
    + [
        "/series/body_position/s_mm",
        "/series/body_height/z_mm",
        "/series/body_velocity/raw",
        "/series/body_velocity/kalman",
        "/series/body_velocity/reference",
        "/series/claw_velocity/claw_front",
        "/series/claw_velocity/claw_rear",
        "/series/claw_velocity/threshold_pos",
        "/series/claw_velocity/threshold_neg",
    ]
    + [f"/series/residual/{r}" for r in ROLES]
)


@pytest.fixture
def rerun_home(tmp_path, monkeypatch):
    """Run rerun CLI calls with a throw-away HOME and analytics off."""
    home = tmp_path / "home"
    home.mkdir()
    env = _analytics.rerun_env()
    env["HOME"] = str(home)
    env.pop("XDG_CONFIG_HOME", None)
    env.pop("XDG_DATA_HOME", None)
    return env


def _rerun(args, env):
    return subprocess.run(
        [_analytics.rerun_executable(), *args], env=env, capture_output=True, text=True, timeout=120
    )


def _chunks(path: Path):
    reader = rrchunk.RrdReader(str(path))
    return [c for c in reader.stream().to_chunks()]


def _rows_per_entity(path: Path) -> dict[str, int]:
    rows: dict[str, int] = {}
    for c in _chunks(path):
        if not c.is_static:
            rows[c.entity_path] = rows.get(c.entity_path, 0) + c.num_rows
    return rows


def _table(path: Path, entity: str, static: bool = False) -> pa.Table:
    batches = [
        c.to_record_batch()
        for c in _chunks(path)
        if c.entity_path == entity and c.is_static == static
    ]
    assert batches, f"no {'static ' if static else ''}chunks for {entity}"
    tabs = [pa.Table.from_batches([b]) for b in batches]
    names = set.intersection(*[set(t.column_names) for t in tabs])
    tab = pa.concat_tables([t.select(sorted(names)) for t in tabs])
    if "frame" in tab.column_names:
        tab = tab.sort_by("frame")
    return tab


def _rgb(u32: int) -> tuple[int, int, int]:
    return ((u32 >> 24) & 255, (u32 >> 16) & 255, (u32 >> 8) & 255)


@pytest.fixture
def trial(tmp_path):
    tracks, kin, meta = make_synthetic_trial(400, seed=3)
    mt = np.linspace(0.0, kin["time_s"].iloc[-1], 150)
    mv = 20.0 + 5.0 * np.sin(2 * np.pi * 50.0 * mt)
    out = build_recording(
        tracks,
        kin,
        meta,
        tmp_path / "rec" / "t.rrd",
        amplitude_mm=0.89,
        model_time_s=mt,
        model_vel_mm_s=mv,
    )
    return out, tracks, kin, meta, mt, mv


def test_recording_verifies_and_has_no_temp_left(trial, rerun_home):
    out, *_ = trial
    r = _rerun(["rrd", "verify", str(out)], rerun_home)
    assert r.returncode == 0, r.stderr
    assert "verified without error" in (r.stdout + r.stderr)
    assert sorted(p.name for p in out.parent.iterdir()) == ["t.rrd"]


def test_entity_paths_and_rows_equal_frame_counts(trial):
    out, tracks, kin, meta, mt, _ = trial
    rows = _rows_per_entity(out)
    for e in PER_FRAME:
        assert rows.get(e) == len(tracks), e
    for cam in (1, 2):
        for r in ROLES:
            assert rows.get(f"/cameras/cam{cam}/points/{r}") == len(tracks)
            assert rows.get(f"/cameras/cam{cam}/points/trail/{r}") == len(tracks)
    assert rows["/series/body_velocity/model"] == len(mt)
    for claw in CLAWS:
        s = kin[f"{claw}_state"].replace("", "unknown").to_numpy()
        n_changes = 1 + int(np.sum(s[1:] != s[:-1]))
        assert rows[f"/states/{claw}"] == n_changes


def test_untracked_frames_are_empty_rows(trial):
    out, tracks, *_ = trial
    for role in ROLES:
        tab = _table(out, f"/world/{role}")
        n_inst = np.array([len(v) for v in tab.column("Points3D:positions").to_pylist()])
        lost = tracks[f"{role}_x_mm"].isna().to_numpy()
        assert lost.any() and (~lost).any()
        np.testing.assert_array_equal(n_inst, (~lost).astype(int))
        pos = np.array([v[0] for v in tab.column("Points3D:positions").to_pylist() if v])
        np.testing.assert_allclose(
            pos,
            tracks.loc[~lost, [f"{role}_x_mm", f"{role}_y_mm", f"{role}_z_mm"]].to_numpy(),
            rtol=1e-6,
        )


def test_claw_state_colours_match_state_table(trial):
    out, tracks, kin, *_ = trial
    state_of = {"": "unknown", "stick": "stick", "forward": "forward", "backward": "backward"}
    for claw in CLAWS:
        tab = _table(out, f"/world/{claw}")
        frames = tab.column("frame").to_numpy()
        colors = tab.column("Points3D:colors").to_pylist()
        states = kin.set_index("frame").loc[frames, f"{claw}_state"].map(state_of).to_numpy()
        seen = set()
        for st, col in zip(states, colors, strict=True):
            if col:
                assert _rgb(col[0]) == CLAW_STATE_COLORS[st]
                seen.add(st)
        assert seen == {"stick", "forward", "backward", "unknown"}
        # the trail points carry the colour of their own frame: the newest point of each row
        trail = _table(out, f"/world/trail/{claw}").column("Points3D:colors").to_pylist()
        for st, col, tcol in zip(states, colors, trail, strict=True):
            if col:
                assert _rgb(tcol[-1]) == CLAW_STATE_COLORS[st]
        # the state timeline uses the same states at the change points
        chg = _table(out, f"/states/{claw}")
        got = [v[0] for v in chg.column("StateChange:state").to_pylist()]
        k = (
            kin.set_index("frame")
            .loc[chg.column("frame").to_numpy(), f"{claw}_state"]
            .map(state_of)
        )
        assert got == k.tolist()


def test_state_colours_are_distinct_and_fixed():
    cols = list(CLAW_STATE_COLORS.values())
    assert len(set(cols)) == 4
    assert set(CLAW_STATE_COLORS) == {"stick", "forward", "backward", "unknown"}


def test_residual_sets_radius_and_scalar(trial):
    out, tracks, *_ = trial
    tab = _table(out, "/world/body")
    radii = np.array([v[0] for v in tab.column("Points3D:radii").to_pylist() if v])
    res = tracks["body_res_px"].dropna().to_numpy()
    order = np.argsort(res)
    assert np.all(np.diff(radii[order]) >= -1e-6)  # monotone in the residual
    assert radii.max() > radii.min()
    sc = _table(out, "/series/residual/body").column("Scalars:scalars").to_pylist()
    got = np.array([v[0] for v in sc if v])
    np.testing.assert_allclose(got, res, rtol=1e-9)


def test_reference_and_threshold_series(trial):
    out, tracks, kin, meta, *_ = trial
    ref = _table(out, "/series/body_velocity/reference").column("Scalars:scalars").to_pylist()
    t = kin["time_s"].to_numpy()
    w = 2 * math.pi * meta["frequency_hz"]
    np.testing.assert_allclose(
        [v[0] for v in ref], 0.89 * w * np.abs(np.sin(w * t)), rtol=1e-9, atol=1e-9
    )
    pos = _table(out, "/series/claw_velocity/threshold_pos").column("Scalars:scalars").to_pylist()
    neg = _table(out, "/series/claw_velocity/threshold_neg").column("Scalars:scalars").to_pylist()
    assert {v[0] for v in pos} == {35.0} and {v[0] for v in neg} == {-35.0}


def test_timelines_time_and_frame(trial):
    out, tracks, *_ = trial
    tab = _table(out, "/world/body")
    np.testing.assert_array_equal(tab.column("frame").to_numpy(), tracks["frame"].to_numpy())
    t_ns = tab.column("time").cast(pa.int64()).to_numpy()
    np.testing.assert_allclose(t_ns * 1e-9, tracks["time_s"].to_numpy(), atol=1e-9)


def test_recording_properties_and_blueprint(trial):
    out, tracks, kin, meta, *_ = trial
    reader = rrchunk.RrdReader(str(out))
    (store,) = reader.recordings()
    assert store.recording_id == recording_id_for(meta["dataset"], meta["trial"])
    assert reader.blueprints(), "no blueprint stored in the recording"
    props = _table(out, "/__properties/trial", static=True).to_pylist()[0]

    def one(v):
        return v[0] if isinstance(v, list) else v

    assert one(props["dataset"]) == meta["dataset"]
    assert one(props["trial"]) == meta["trial"]
    assert one(props["setup"]) == meta["setup"]
    assert one(props["frequency_hz"]) == pytest.approx(meta["frequency_hz"])
    assert one(props["amplitude"]) == pytest.approx(meta["amplitude"])
    assert one(props["amplitude_mm"]) == pytest.approx(0.89)
    name = _table(out, "/__properties", static=True).column("RecordingInfo:name").to_pylist()[0]
    assert one(name) == f"{meta['dataset']}/{meta['trial']}"


def test_recording_id_deterministic_and_reruns_semantically_equal(tmp_path, rerun_home):
    tracks, kin, meta = make_synthetic_trial(120, seed=1, n_cams=0)
    a = build_recording(tracks, kin, meta, tmp_path / "a.rrd", amplitude_mm=0.5)
    b = build_recording(tracks, kin, meta, tmp_path / "b.rrd", amplitude_mm=0.5)
    assert recording_id_for("d", "t1") == recording_id_for("d", "t1") != recording_id_for("d", "t2")
    assert (
        rrchunk.RrdReader(str(a)).recordings()[0].recording_id
        == rrchunk.RrdReader(str(b)).recordings()[0].recording_id
    )
    r = _rerun(["rrd", "compare", "--unordered", str(a), str(b)], rerun_home)
    assert r.returncode == 0, r.stdout + r.stderr


def test_no_camera_columns_means_no_camera_entities(tmp_path):
    tracks, kin, meta = make_synthetic_trial(50, seed=2, n_cams=0)
    out = build_recording(tracks, kin, meta, tmp_path / "x.rrd", amplitude_mm=None)
    rows = _rows_per_entity(out)
    assert not any(e.startswith("/cameras") for e in rows)
    assert "/series/body_velocity/reference" not in rows
    assert rows["/world/body"] == 50


def test_multi_trial_tables_are_filtered(tmp_path):
    t1, k1, meta = make_synthetic_trial(60, seed=4, trial="a")
    t2, k2, _ = make_synthetic_trial(90, seed=5, trial="b")
    out = build_recording(
        pd.concat([t2, t1]), pd.concat([k1, k2]), meta, tmp_path / "a.rrd", amplitude_mm=1.0
    )
    assert _rows_per_entity(out)["/world/claw_rear"] == 60


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda t, k: (t.drop(columns=["claw_rear_z_mm"]), k), "claw_rear_z_mm"),
        (lambda t, k: (t, k.drop(columns=["body_vel_kf_mm_s"])), "body_vel_kf_mm_s"),
        (
            lambda t, k: (
                t,
                k.assign(claw_front_state=k["claw_front_state"].where(k.index != 7, "slide")),
            ),
            "frame 7: claw state .slide.",
        ),
        (lambda t, k: (pd.concat([t, t.iloc[[3]]]), k), "more than once"),
    ],
)
def test_bad_tables_raise_data_error(tmp_path, mutate, match):
    tracks, kin, meta = make_synthetic_trial(30, seed=6)
    t, k = mutate(tracks, kin)
    with pytest.raises(DataError, match=match):
        build_recording(t, k, meta, tmp_path / "bad.rrd", amplitude_mm=1.0)
    assert not any(tmp_path.iterdir()), "a failed write must leave no file behind"


def test_model_series_validation(tmp_path):
    tracks, kin, meta = make_synthetic_trial(30, seed=7)
    with pytest.raises(DataError, match="model_time_s has 5 values"):
        build_recording(tracks, kin, meta, tmp_path / "m.rrd", amplitude_mm=1.0,
                        model_time_s=np.arange(5.0), model_vel_mm_s=np.arange(6.0))  # fmt: skip
    with pytest.raises(DataError, match="both"):
        build_recording(
            tracks, kin, meta, tmp_path / "m.rrd", amplitude_mm=1.0, model_time_s=np.arange(5.0)
        )


# ----------------------------------------------------------------------------- analytics


def test_rerun_env_turns_analytics_off(monkeypatch):
    monkeypatch.setenv("FORCE_RERUN_ANALYTICS", "1")
    monkeypatch.delenv("CI", raising=False)
    env = _analytics.rerun_env()
    assert "FORCE_RERUN_ANALYTICS" not in env and env["CI"] == "1"


def test_rerun_cli_reports_analytics_disabled(trial, rerun_home):
    out, *_ = trial
    env = dict(rerun_home, RUST_LOG="re_analytics=debug", FORCE_RERUN_ANALYTICS="1")
    env = _analytics.rerun_env(env)
    r = _rerun(["rrd", "verify", str(out)], env)
    assert r.returncode == 0
    assert "Analytics disabled" in r.stderr
    home = Path(rerun_home["HOME"])
    assert not list(home.rglob("analytics*")), "rerun wrote an analytics config/session"


def test_writing_a_recording_starts_no_analytics(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]);"
        "from viewer_helpers import make_synthetic_trial;"
        "from threep_analysis.viewer.recording import build_recording;"
        "t, k, m = make_synthetic_trial(50, 0);"
        "build_recording(t, k, m, sys.argv[2], amplitude_mm=1.0)"
    )
    env = {
        k: v for k, v in os.environ.items() if k not in ("CI", "XDG_CONFIG_HOME", "XDG_DATA_HOME")
    }
    env.update(HOME=str(home), FORCE_RERUN_ANALYTICS="1")
    r = subprocess.run([sys.executable, "-c", code, str(Path(__file__).parent), str(tmp_path / "o.rrd")],
                       env=env, capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "o.rrd").is_file()
    assert list(home.rglob("*")) == []


# ----------------------------------------------------------------------------- batch


def _dataset(tmp_path):
    specs = [("t_free_50_a", "free", 50.0, 1.0, True), ("t_free_50_b", "free", 50.0, 1.0, True),
             ("t_free_90_a", "free", 90.0, 0.5, True), ("t_free_90_b", "free", 90.0, 1.0, False),
             ("t_tun_50_a", "tunnel", 50.0, 1.0, True)]  # fmt: skip
    tracks, kins, rows = [], [], []
    for i, (tid, setup, f, amp, used) in enumerate(specs):
        t, k, _ = make_synthetic_trial(40 + 10 * i, seed=10 + i, trial=tid, frequency_hz=f)
        tracks.append(t)
        kins.append(k)
        rows.append({"trial": tid, "setup": setup, "amplitude": amp, "frequency_hz": f, "mean_speed_mm_s": 1.0,
                     "vertical_sd_mm": 0.1, "n_cycles": 5, "used": used, "reason": ""})  # fmt: skip
    d = tmp_path / "results" / "demo"
    (d / "tracks").mkdir(parents=True)
    (d / "locomotion").mkdir()
    pd.concat(tracks).to_parquet(d / "tracks" / "locomotion.parquet")
    pd.concat(kins).to_parquet(d / "locomotion" / "kinematics.parquet")
    pd.DataFrame(rows).to_csv(d / "locomotion" / "trials.csv", index=False)
    return d, pd.DataFrame(rows)


def test_select_trials_default_one_per_setup_and_frequency(tmp_path):
    _, trials = _dataset(tmp_path)
    got = select_trials(trials, "default")
    assert got == ["t_free_50_a", "t_free_90_a", "t_tun_50_a"]  # used beats higher amplitude
    assert select_trials(trials, "all") == trials["trial"].tolist()
    assert select_trials(trials, ["t_tun_50_a", "t_tun_50_a"]) == ["t_tun_50_a"]
    with pytest.raises(DataError, match="nope"):
        select_trials(trials, ["nope"])


def test_write_recordings_batch(tmp_path):
    d, trials = _dataset(tmp_path)
    seen = []

    def model(meta, t):
        seen.append(meta["frequency_hz"])
        return np.full(t.shape, 10.0)

    paths = write_recordings(d / "tracks" / "locomotion.parquet", d / "locomotion" / "kinematics.parquet",
                             d / "locomotion" / "trials.csv", d / "viewer", ["t_free_90_a", "t_tun_50_a"],
                             amplitude_mm=0.8, model_velocity=model)  # fmt: skip
    assert [p.name for p in paths] == ["t_free_90_a.rrd", "t_tun_50_a.rrd"]
    assert seen == [90.0, 50.0]
    idx = json.loads((d / "viewer" / "index.json").read_text())
    assert idx["dataset"] == "demo"
    assert idx["trials"]["t_free_90_a"]["amplitude_mm"] == pytest.approx(0.4)  # 0.8 mm x drive 0.5
    rows = _rows_per_entity(paths[0])
    assert rows["/world/body"] == 60 and rows["/series/body_velocity/model"] == 60
    props = _table(paths[0], "/__properties/trial", static=True).to_pylist()[0]
    assert props["dataset"] in ("demo", ["demo"])
    # a new selection removes the recordings it no longer lists (never a stale one)
    again = write_recordings(d / "tracks" / "locomotion.parquet",
                             d / "locomotion" / "kinematics.parquet",
                             d / "locomotion" / "trials.csv", d / "viewer", ["t_tun_50_a"])
    assert sorted(p.name for p in (d / "viewer").glob("*.rrd")) == [again[0].name]
    assert list(json.loads((d / "viewer" / "index.json").read_text())["trials"]) == ["t_tun_50_a"]


# ----------------------------------------------------------------------------- open


def test_native_viewer_without_display_fails_clearly(trial, monkeypatch):
    from threep_analysis.viewer.open import ViewerError, open_trial

    out, *_ = trial
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if not sys.platform.startswith("linux"):
        pytest.skip("display detection is Linux-specific")
    with pytest.raises(ViewerError, match="no display"):
        open_trial(out)
    with pytest.raises(ViewerError, match="no such recording"):
        open_trial(out.parent / "missing.rrd", web=True)


def _listen_addrs(port: int) -> set[str]:
    addrs = set()
    for f in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(f):
            continue
        for line in Path(f).read_text().splitlines()[1:]:
            parts = line.split()
            local, state = parts[1], parts[3]
            ip, p = local.rsplit(":", 1)
            if state == "0A" and int(p, 16) == port:
                addrs.add(ip)
    return addrs


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/net/tcp")
def test_web_viewer_binds_loopback_only(trial):
    import urllib.request

    from threep_analysis.viewer.open import free_port, start_viewer, stop_viewer

    out, *_ = trial
    port = free_port()
    proc, url = start_viewer(out, web=True, port=port)
    try:
        assert url.startswith(f"http://127.0.0.1:{port}/")
        assert _listen_addrs(port) == {"0100007F"}  # 127.0.0.1, and nothing else
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as resp:
            assert resp.status == 200
    finally:
        stop_viewer(proc)


def _proc_children(pid: int) -> set[int]:
    """Every descendant of ``pid`` (from /proc/*/stat)."""
    parent = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            parent[int(d.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        kids = {c for c, pp in parent.items() if pp == p}
        out |= kids
        todo += list(kids)
    return out


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGHUP", "SIGINT", "SIGKILL"])
def test_threep_view_web_stops_its_server_on_a_signal(trial, sig):
    """`threep view --web` stopped by SIGTERM, SIGHUP or SIGINT exits 0 saying so, and its
    rerun server (web port and gRPC port) is gone with every child process; after SIGKILL
    (no handler runs) the kernel's parent-death signal stops the server too."""
    import select
    from urllib.parse import parse_qs, urlparse

    from threep_analysis.viewer.open import free_port

    out, *_ = trial
    port = free_port()
    cmd = [sys.executable, "-m", "threep_analysis.cli", "view", "some_trial", "--rrd", str(out),
           "--web", "--port", str(port)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "CI": "1"})
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 60)
        assert ready, "threep view printed no URL within 60 s"
        line = proc.stdout.readline()
        assert line.startswith("rerun web viewer for t.rrd: http://127.0.0.1:"), line
        proxy = parse_qs(urlparse(line.split()[5]).query)["url"][0]
        grpc = int(urlparse(proxy.replace("rerun+http", "http")).port)
        kids = _proc_children(proc.pid)
        assert kids and all(_alive(k) for k in kids)
        assert _listen_addrs(port) == {"0100007F"} and _listen_addrs(grpc) == {"0100007F"}
        proc.send_signal(getattr(signal, sig))
        rc = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = proc.stderr.read()
    if sig == "SIGKILL":
        assert rc == -signal.SIGKILL
    else:
        assert rc == 0, err
        assert f"stopped the rerun viewer ({sig})" in err and "Traceback" not in err, err
    deadline = time.monotonic() + (15 if sig == "SIGKILL" else 0)
    while True:  # after SIGKILL the orphaned server gets its SIGTERM from the kernel
        left = [k for k in kids if _alive(k)]
        ports = _listen_addrs(port) | _listen_addrs(grpc)
        if not (left or ports) or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    assert left == [] and ports == set(), (left, ports)


def test_write_trial_to_any_path(tmp_path):
    from threep_analysis.viewer.batch import write_trial

    d, _ = _dataset(tmp_path)
    out = write_trial(d / "tracks" / "locomotion.parquet", d / "locomotion" / "kinematics.parquet",
                      d / "locomotion" / "trials.csv", "t_tun_50_a", tmp_path / "sub" / "mine.rrd",
                      dataset="demo", amplitude_mm=0.8)  # fmt: skip
    assert out.is_file() and sorted(p.name for p in out.parent.iterdir()) == ["mine.rrd"]
    assert _rows_per_entity(out)["/world/body"] == 80


def _blueprint_views(path: Path) -> dict[str, dict]:
    """View blueprint id -> {"name", "origin", "legend_visible"} read back from the .rrd."""
    reader = rrchunk.RrdReader(str(path))
    (bp,) = reader.blueprints()
    views: dict[str, dict] = {}
    for c in reader.stream(store=bp).to_chunks():
        parts = c.entity_path.strip("/").split("/")
        if parts[0] != "view":
            continue
        rb = c.to_record_batch()
        v = views.setdefault(parts[1], {})
        for col, key in (("ViewBlueprint:display_name", "name"),
                         ("ViewBlueprint:space_origin", "origin"),
                         ("PlotLegend:visible", "legend_visible")):
            if col in rb.schema.names:
                v[key] = rb.column(col).to_pylist()[-1][0]
    return {v["origin"]: v for v in views.values() if "origin" in v}


def test_blueprint_legends_hidden_and_colour_keys_in_titles(trial):
    """No legend box covers a plot; the colour keys (claw states included) are the titles."""
    out, *_ = trial
    views = _blueprint_views(out)
    plots = [o for o in views if o.startswith("series/")]
    assert sorted(plots) == ["series/body_height", "series/body_position", "series/body_velocity",
                             "series/claw_velocity", "series/residual"]
    assert all(views[o].get("legend_visible") is False for o in plots)
    assert views["states"]["name"] == ("claw state: blue stick \u00b7 orange forward slip \u00b7 "
                                       "purple backward slip \u00b7 grey unknown")
    assert views["series/body_velocity"]["name"] == (
        "body velocity (mm/s): grey raw \u00b7 sky blue Kalman \u00b7 "
        "green A\u03c9|sin \u03c9t| \u00b7 vermilion model")
    assert views["series/claw_velocity"]["name"] == (
        "claw velocity rel. ground (mm/s): orange front \u00b7 sky blue rear \u00b7 "
        "vermilion \u00b135 mm/s")
    assert views["series/residual"]["name"] == (
        "residual (px): light grey body \u00b7 orange front \u00b7 sky blue rear")
    assert views["series/body_position"]["name"] == "body position along path (mm)"
    # the key's colours are the colours the states are logged with
    from threep_analysis.viewer.recording import COLOR_NAMES

    for state, label in (("stick", "stick"), ("forward", "forward slip"),
                         ("backward", "backward slip"), ("unknown", "unknown")):
        assert f"{COLOR_NAMES[CLAW_STATE_COLORS[state]]} {label}" in views["states"]["name"]


def test_blueprint_key_lists_only_logged_series(tmp_path):
    tracks, kin, meta = make_synthetic_trial(60, seed=5, n_cams=0)
    out = build_recording(tracks, kin, meta, tmp_path / "t.rrd", amplitude_mm=None,
                          threshold_mm_s=50.0)
    views = _blueprint_views(out)
    assert views["series/body_velocity"]["name"] == (
        "body velocity (mm/s): grey raw \u00b7 sky blue Kalman")
    assert views["series/claw_velocity"]["name"].endswith("vermilion \u00b150 mm/s")
