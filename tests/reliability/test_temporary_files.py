"""Item 5 of issue 13: the temporary files of an atomic write cut short by a kill
(``.checkpoint.pt.*.tmp``, up to the size of a full replay buffer) are removed when the run starts
or resumes, and nothing else is."""

from __future__ import annotations

from pathlib import Path

from morph import train
from morph.run_dir import DONE_FILE

from .tiny import TINY_RUN


def _leak(run_dir: Path) -> list[Path]:
    """What a kill during ``save_checkpoint`` / ``atomic_write_bytes`` leaves behind."""
    run_dir.mkdir(parents=True, exist_ok=True)
    leaked = [run_dir / ".checkpoint.pt.k2x9q1.tmp", run_dir / ".metrics.csv.a8b7c6.tmp"]
    leaked[0].write_bytes(b"\0" * 1_000_000)
    leaked[1].write_text("step,wall_time\n")
    return leaked


def test_a_resume_removes_leaked_temporaries(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    assert train.main([*TINY_RUN, "--total-steps", "100", "--run-dir", str(run)]) == 0
    leaked = _leak(run)
    keep = run / "notes.tmp"  # not a temporary of morph's: left alone
    keep.write_text("mine")
    capsys.readouterr()
    assert train.main(["--resume", "--total-steps", "200", "--run-dir", str(run)]) == 0
    assert not any(p.exists() for p in leaked)
    assert keep.read_text() == "mine"
    out = capsys.readouterr().out
    assert "removed 2 temporary file(s) (1.0 MB)" in out and ".checkpoint.pt.k2x9q1.tmp" in out
    assert (run / DONE_FILE).exists()


def test_a_fresh_start_removes_leaked_temporaries(tmp_path: Path) -> None:
    run = tmp_path / "run"
    leaked = _leak(run)
    assert train.main([*TINY_RUN, "--total-steps", "100", "--run-dir", str(run)]) == 0
    assert not any(p.exists() for p in leaked)
    assert not list(run.glob(".*.tmp"))
