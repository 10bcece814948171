"""Recordings that cannot be written are loud and never hang: a full disk (a tiny tmpfs) or a
read-only folder names every such recording in one line, counts it in the summary and makes
the exit status 1, on the process pool and serially; their streams are released.

Needs ``mount -t tmpfs`` (root, as in CI's container): skipped, saying so, where mounting is
impossible. Each run has a hang guard (the issue saw 4 of 7 pool runs hang at 99/100; a CI run
hung in Rerun's disconnect after its file writer met the full disk, which the relay prevents).
"""

from __future__ import annotations

import gc
import os
import re
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest
from helpers import bowl, suite, write


def _text(trials: int) -> str:
    scen = bowl("eq1", ndiv=5, f=6, budget=2000, stop='"budget"')
    return suite("full", trials, 5, scen)


#: a run that takes longer than this has hung (it takes ~15 s on 2 loaded cores)
HANG_GUARD_S = 400


def _mount(where: Path, size: str, *options: str) -> str | None:
    """Mount a tmpfs of ``size`` at ``where``; the reason it cannot be, or None."""
    where.mkdir(parents=True, exist_ok=True)
    opts = ",".join([f"size={size}", *options])
    try:
        proc = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(where)],
            capture_output=True,
            text=True,
            timeout=30,
        )
    except (OSError, subprocess.TimeoutExpired) as err:
        return f"cannot run mount: {err}"
    if proc.returncode != 0:
        return f"cannot mount a tmpfs here (needs root): {proc.stderr.strip()}"
    return None


@pytest.fixture
def tiny(tmp_path):
    """``tmp_path/recordings``: a 1100 KiB tmpfs (room for 3 of the suite's recordings)."""
    where = tmp_path / "recordings"
    why = _mount(where, "1100k")
    if why:
        pytest.skip(why)
    yield where
    subprocess.run(["umount", "-l", str(where)], check=False, timeout=60)


@pytest.fixture
def read_only(tmp_path):
    where = tmp_path / "recordings"
    why = _mount(where, "1m", "ro")
    if why:
        pytest.skip(why)
    yield where
    subprocess.run(["umount", "-l", str(where)], check=False, timeout=60)


def run_suite(tmp_path: Path, executor: str, trials: int = 20) -> subprocess.CompletedProcess:
    write(tmp_path, _text(trials), "s.toml")
    cmd = [sys.executable, "-m", "harness.cli", "run", "s.toml", "--record", "all"]
    cmd += ["--executor", executor, "--no-report", "--no-estimate"]
    cmd += ["--db", str(tmp_path / f"{uuid.uuid4().hex}.sqlite")]
    try:
        return subprocess.run(
            cmd, cwd=tmp_path, capture_output=True, text=True, timeout=HANG_GUARD_S
        )
    except subprocess.TimeoutExpired as err:
        pytest.fail(
            f"hillbench run --executor {executor} hung with a full recordings disk "
            f"(killed after {HANG_GUARD_S} s); its output: {err.stdout!r} {err.stderr!r}"
        )


def check_loud(proc: subprocess.CompletedProcess, root: Path, trials: int) -> list[str]:
    """Status 1; every recording not written named once; the summary counts what is good."""
    from harness.recording.reading import has_footer

    assert proc.returncode == 1, proc.stdout + proc.stderr
    named = re.findall(r"^recording not written: (\S+\.rrd): (.+)$", proc.stderr, re.M)
    assert named, proc.stderr
    assert len({p for p, _ in named}) == len(named)  # each once
    files = sorted(root.rglob("*.rrd"))
    good = [f for f in files if f.stat().st_size > 0 and has_footer(f)]
    listed = {p for p, _ in named}
    # every file that is not complete is named, and nothing complete is
    assert {str(f.relative_to(root.parent)) for f in files if f not in good} <= listed
    assert not {str(f.relative_to(root.parent)) for f in good} & listed
    assert len(good) + len(named) == 2 * trials  # every recorded trial accounted for
    summary = re.search(r"recordings: \S+  \((\d+) \.rrd files, (\d+) of this run's", proc.stdout)
    assert summary, proc.stdout
    assert (int(summary.group(1)), int(summary.group(2))) == (len(good), len(named))
    assert "Traceback" not in proc.stderr
    # Rerun's own file writer never met the failure (the relay did): when it does, its
    # flush and disconnect can block for ever, which hung a CI run
    assert "Failed to write log stream" not in proc.stderr, proc.stderr
    return [why for _, why in named]


@pytest.mark.parametrize("executor", ["process", "serial"])
def test_a_full_disk_is_loud_and_never_hangs(tiny, tmp_path, executor):
    proc = run_suite(tmp_path, executor)
    reasons = check_loud(proc, tiny, trials=20)
    assert any("No space left on device" in r or "no space left" in r for r in reasons), reasons
    assert "ran 40 trials" in proc.stdout  # the trials themselves all ran and are stored


def test_a_read_only_folder_is_loud(read_only, tmp_path):
    proc = run_suite(tmp_path, "serial", trials=3)
    reasons = check_loud(proc, read_only, trials=3)
    assert all("Read-only file system" in r for r in reasons), reasons


def _threads() -> int:
    return len(os.listdir("/proc/self/task"))


def test_failed_recordings_release_their_streams(tiny, registry, tmp_path):
    """Each rerun stream has writer threads; recordings that fail (disk full) and recorders
    dropped without ending (their trial raised) must not leave them behind."""
    from harness.engine.trial import run_trial
    from harness.recording import TrialRecorder
    from harness.scenario import load_suite

    write(tmp_path, _text(12), "s.toml")
    specs = load_suite(tmp_path / "s.toml", registry).trial_specs()
    # warm up: the first recorder starts rerun's process-wide threads
    warm = TrialRecorder(tmp_path / "warm.rrd", "warm")
    run_trial(specs[0], registry, listener=warm)
    gc.collect()
    before = _threads()
    errors = []
    for i, spec in enumerate(specs):
        recorder = TrialRecorder(tiny / f"t{i}.rrd", spec.identity())
        result = run_trial(spec, registry, listener=recorder)
        errors.append(recorder.error)
        if recorder.error:
            from harness.recording.guard import recording_failure

            assert recording_failure(result) == (str(tiny / f"t{i}.rrd"), recorder.error)
    assert sum(e is not None for e in errors) >= len(specs) - 4  # the disk filled up
    # a recorder dropped mid-trial (as when a plugin raises): its stream closes all the same
    for i in range(5):
        dropped = TrialRecorder(tmp_path / f"dropped{i}.rrd", f"dropped{i}")
        from harness.engine.trial import build_parts

        parts = build_parts(specs[i], registry)
        dropped.start({"spec": specs[i], "parts": parts, "targets": []})
        del dropped
    gc.collect()
    # a stream left open keeps 2 threads for the life of the process (76 more threads for
    # these 29 streams before the fix), and so did each layout rerun's send_blueprint builds
    # (2 per recording, before blueprint.send): all are gone but the last sweep's
    assert _threads() - before <= 2, (before, _threads())
    from harness.recording.reading import has_footer

    assert all(has_footer(tmp_path / f"dropped{i}.rrd") for i in range(5))


def test_has_footer_says_what_rerun_says(tmp_path):
    """has_footer reads an .rrd file's last bytes; rerun's reader, which opens the file, must
    agree on a complete recording, on it cut short anywhere, on junk and on an empty file."""
    import warnings

    import rerun as rr

    from harness.recording.reading import has_footer

    path = tmp_path / "whole.rrd"
    rec = rr.RecordingStream("hillbench-test", recording_id="footer")
    rec.save(str(path))
    rec.log("points", rr.Points3D(np.arange(300, dtype=np.float32).reshape(100, 3)))
    rec.flush()
    rec.disconnect()
    data = path.read_bytes()
    cases = {"whole": data, "empty": b"", "junk": b"not a recording " * 40}
    for cut in (1, 4, 12, 31, 32, 33, len(data) // 2, len(data) - 40):
        cases[f"cut{cut}"] = data[:-cut]

    def rerun_says(file) -> bool:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                rr.chunk.RrdReader(str(file))
            except Exception:  # noqa: BLE001 - not a recording
                return False
        return not any("no footer" in str(w.message) for w in caught)

    said = {}
    for name, content in cases.items():
        file = tmp_path / f"{name}.rrd"
        file.write_bytes(content)
        said[name] = (has_footer(file), rerun_says(file))
    assert said["whole"] == (True, True)
    assert all(ours == theirs for ours, theirs in said.values()), said
    assert not has_footer(tmp_path / "missing.rrd")
