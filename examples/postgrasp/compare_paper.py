"""The paper's Fig. 6 figures beside manip's, as Markdown, from `manip analyse --json`.

    python3 examples/postgrasp/compare_paper.py analyse.json            # print the section
    python3 examples/postgrasp/compare_paper.py analyse.json REPORT.md  # insert it there
    python3 examples/postgrasp/compare_paper.py analyse.json REPORT.md MODELS  # and the
        # recalibration maps of MODELS/task-T-calibrated (written by `fit-task --calibrate`)

In a report the section goes before its provenance table (or at the end if it has none).

Standard library only (run by examples/postgrasp/results.sh with any python3).
"""

from __future__ import annotations

import json
import sys

# Section 4: "Dropping increases from 80% to near 100% success, placing increases from 40%
# to 60%, and insertion increases from 50% to 60%" (success without a threshold → with).
PAPER = {"drop": ("80%", "~100%"), "place": ("40%", "60%"), "insert": ("50%", "60%")}
ECE_TARGET = 0.05  # issue 5's target for every task
KEPT = (0.5, 0.25)


def at(curve: dict, fraction: float) -> str:
    """Success of the kept at the highest threshold that keeps at least ``fraction``."""
    i = max((j for j, k in enumerate(curve["kept"]) if k >= fraction - 1e-12), default=0)
    return (
        f"{100 * curve['success_rate'][i]:.0f}% [{100 * curve['lo'][i]:.0f}, "
        f"{100 * curve['hi'][i]:.0f}] (t = {curve['threshold'][i]:.2f})"
    )


def section(path: str) -> list[str]:
    """The Markdown lines of the comparison, from the analyse JSON at ``path``."""
    with open(path, encoding="utf-8") as fh:
        kinds = json.load(fh)["kinds"]
    entries = kinds.get("collect-task", {}).get("calibration", {})
    out: list[str] = []
    add = out.append
    add("## Comparison with the paper\n")
    add(
        "Success rate without a threshold and with one (paper, section 4 and Fig. 6), beside "
        "manip's on its validation trials: all judged grasps, and the top half and quarter "
        "by predicted probability (95% Wilson intervals, t the abort threshold). ECE target "
        f"(issue 5): at most {ECE_TARGET}.\n"
    )
    cols = ["task", "paper: all → thresholded", "manip: trials", "manip: all"]
    cols += [f"manip: top {100 * k:g}%" for k in KEPT] + [
        "ECE",
        "ECE before recalibration",
        "ECE if calibrated",
    ]
    add("| " + " | ".join(cols) + " |")
    add("| " + " | ".join("---" for _ in cols) + " |")
    for task in ("place", "drop", "insert"):
        paper = " → ".join(PAPER[task])
        e = entries.get(task)
        if e is None:
            add("| " + " | ".join([task, paper, "0"] + ["–"] * (len(cols) - 3)) + " |")
            continue
        c = e["curve"]
        cells = [task, paper, str(e["n"]), at(c, 1.0), *(at(c, k) for k in KEPT)]
        ok = "" if e["ece"] <= ECE_TARGET else " (above target)"
        raw = e.get("ece_raw")
        cells += [f"{e['ece']:.3f}{ok}", "–" if raw is None else f"{raw:.3f}"]
        cells += [f"{e['ece_if_calibrated']:.3f}"]
        add("| " + " | ".join(cells) + " |")
    add(
        "\nWhere the simulation departs from the paper's set-up by design (the simulated "
        "hand, its singulation rate, the teleported transfer, retries from a refilled bin) "
        "and what that does to these figures: docs/post-grasp.md, sections *Deviations from "
        "the paper* and *Known limitations*.\n"
    )
    return out


def recalibration(models: str) -> list[str]:
    """The Markdown lines of the recalibration maps found in ``models``."""
    import os

    rows = []
    for task in ("place", "drop", "insert"):
        path = os.path.join(models, f"task-{task}-calibrated", "model.json")
        if not os.path.isfile(path):
            continue
        with open(path, encoding="utf-8") as fh:
            c = json.load(fh).get("info", {}).get("calibration", {})
        cross = c.get("ece_crossfit")
        rows.append(
            f"| {task} | {c['trials']} | {c['mean_predicted_raw']:.3f} | "
            f"{100 * c['success_rate']:.1f}% | " + " | ".join(f"{v:.3f}" for v in c["map"]) + " | "
            f"{c['ece_raw']:.3f} | {'–' if cross is None else f'{cross:.3f}'} |"
        )
    if not rows:
        return []
    return [
        "## Recalibration\n",
        "The map P ↦ σ(a ln P − b ln(1 − P) + c) (beta calibration) of each task model's "
        "raw predictions (Eq. 6) onto the "
        "outcomes of predicted trials of its own (`manip fit-task --calibrate`; grasps "
        "other than the validation's), which the validation above applies: the same "
        "actions, calibrated probabilities. ECE cross-fitted: the map fitted on one half "
        "of these trials, judged on the other.\n",
        "| task | trials | mean raw prediction | observed | a | b | c | ECE raw "
        "| ECE cross-fitted |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        *rows,
        "",
    ]


def main(args: list[str]) -> None:
    lines = section(args[0])
    if len(args) > 2:
        lines += recalibration(args[2])
    text = "\n".join(lines)
    if len(args) < 2:
        sys.stdout.write(text)
        return
    with open(args[1], encoding="utf-8") as fh:
        report = fh.read()
    head, mark, tail = report.partition("\n## Provenance")
    report = f"{head}\n{text}{mark}{tail}" if mark else f"{report}\n{text}"
    with open(args[1], "w", encoding="utf-8") as fh:
        fh.write(report)


if __name__ == "__main__":
    main(sys.argv[1:])
