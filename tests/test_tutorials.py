"""docs/tutorials: every command a reader is told to run is run here, in order, in a fresh
folder, as the reader would run it: a ``title="FILE"`` block is written to FILE, a ``bash``
block runs in bash, a ``python`` block in a new interpreter (its stdin), each in that folder.
Then what the prose says of the results is checked on the files they wrote."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TUTORIALS = REPO / "docs" / "tutorials"
# a fenced block: its language, the rest of its info string, its body
FENCE = re.compile(r"^```(\w+)([^\n]*)\n(.*?)^```\s*$", re.MULTILINE | re.DOTALL)
TITLE = re.compile(r'title="([^"]+)"')
RUN = {"bash": ["bash", "-euo", "pipefail", "-s"], "python": [sys.executable, "-"]}


def blocks(path: Path) -> list[tuple[str, str | None, str]]:
    """``(language, file name or None, body)`` of every fenced block of ``path``, in order."""
    out = []
    for lang, info, body in FENCE.findall(path.read_text()):
        title = TITLE.search(info)
        out.append((lang, title.group(1) if title else None, body))
    return out


def follow(path: Path, folder: Path) -> list[str]:
    """Do what the tutorial ``path`` says, in ``folder``; the stdout of each command run."""
    env = {
        **os.environ,
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",  # phantom-mmac
        "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
        "OMP_NUM_THREADS": "1",
        "MPLBACKEND": "Agg",
    }
    outputs = []
    for lang, title, body in blocks(path):
        if title is not None:
            (folder / title).write_text(body)
        elif lang in RUN:
            done = subprocess.run(
                RUN[lang], input=body, cwd=folder, env=env, capture_output=True, text=True,
                timeout=600,
            )  # fmt: skip
            assert done.returncode == 0, f"{path.name}: {body}\n{done.stderr[-3000:]}"
            outputs.append(done.stdout)
    return outputs


def _kinds(path: Path) -> list[str]:
    return [title and "file" or lang for lang, title, _ in blocks(path)]


def test_the_extraction_finds_every_block_kind():
    text = (
        "```python title=\"a.py\"\nx = 1\n```\n\ntext\n\n```bash\necho hi\n```\n"
        "```python\nprint(2)\n```\n```toml\n[a]\n```\n"
    )
    assert FENCE.findall(text) == [
        ("python", ' title="a.py"', "x = 1\n"),
        ("bash", "", "echo hi\n"),
        ("python", "", "print(2)\n"),
        ("toml", "", "[a]\n"),
    ]


def test_own_controller(tmp_path):
    path = TUTORIALS / "own_controller.md"
    assert _kinds(path) == ["file", "python", "bash", "python", "file", "bash", "bash", "toml"]
    outputs = follow(path, tmp_path)
    assert outputs[0] == "PDGravity keeps the contract\n"
    runs = {}
    for folder in sorted((tmp_path / "results").glob("run-*")):
        summary = json.loads((folder / "summary.json").read_text())
        for name, sc in summary["scenarios"].items():
            runs[name] = {k: r["metrics"]["rms_error_norm"]["mean"] for k, r in sc["runs"].items()}
    # section 3: well below PD's, and below CAC's on the plant whose gravity it knows
    paper = runs["paper_state_feedback"]
    assert paper["mine"] < paper["cac"] and paper["mine"] < 0.5 * paper["pd"], paper
    assert set(runs["payload_step_mine"]) == {"cac", "mine"}  # section 5
    # section 4: the table, then the sentence
    assert outputs[2].startswith("| run | RMS ‖e‖ [rad] |")
    change = r"([\d.]+ % (lower|higher)|equal)"
    said = rf"^mine: (not distinguishable from cac's: {change} \[|{change} than cac's \[)"
    assert re.search(said, outputs[2], re.MULTILINE), outputs[2]
    board = json.loads((tmp_path / "results" / "board.json").read_text())  # section 6
    assert set(board["configuration"]["policies"]) == {"cac", "mine"}
    assert "these are not the track's numbers" in (tmp_path / "results" / "board.md").read_text()


def test_own_agent(tmp_path):
    pytest.importorskip("stable_baselines3")
    path = TUTORIALS / "own_agent.md"
    assert _kinds(path) == ["python", "bash", "file", "bash", "bash"]
    follow(path, tmp_path)
    assert (tmp_path / "ppo_phantom.zip").is_file()
    runs = {}
    for folder in sorted((tmp_path / "results").glob("run-*")):
        summary = json.loads((folder / "summary.json").read_text())
        runs.update(summary["scenarios"])
    paper = runs["paper_state_feedback"]["runs"]
    assert paper["me"]["policy"] == "sb3:PPO:ppo_phantom.zip"
    # section 2: it loses to every controller; an episode may end at a joint limit
    rms = {k: r["metrics"]["rms_error_norm"]["mean"] for k, r in paper.items()}
    assert rms["me"] > max(rms["pd"], rms["cac"]), rms
    assert set(paper["me"]["termination_reasons"]) <= {"", "joint_limit_exceeded"}
    assert list(runs["randomized_me"]["runs"]) == ["cac", "me"]  # section 3
    board = json.loads((tmp_path / "results" / "board.json").read_text())
    assert set(board["configuration"]["policies"]) == {"pd", "cac", "me"}
