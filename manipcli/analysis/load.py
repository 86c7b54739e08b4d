"""Finding run files, reading them, and filtering runs and trials with ``--where``.

A run's *parameters* are everything known about how it was made, as one flat dict:
its resolved config as dotted leaves (``executor.workers``), the options of its command
line (``--hand barrett`` → ``hand``), the scalar values of its summary, and ``command``,
``seed`` and ``manip_version``. Trial records are flattened the same way
(``{"pose": {"x": 1}}`` → ``pose.x``).
"""

from __future__ import annotations

import glob
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from manipcli.errors import BadInput
from manipcli.runs.reader import Run, read_run

GLOB_CHARS = set("*?[")


def flatten(value: Any, prefix: str = "") -> dict[str, Any]:
    """Nested dicts as one dict of dotted keys; lists and scalars are leaves."""
    if not isinstance(value, dict):
        return {prefix: value} if prefix else {}
    out: dict[str, Any] = {}
    for key, item in value.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(item, dict) and item:
            out.update(flatten(item, name))
        else:
            out[name] = item
    return out


def argv_options(argv: list[str]) -> tuple[dict[str, Any], list[str]]:
    """Options (``--hand barrett`` → ``{"hand": "barrett"}``, bare flags → True) and positionals.

    ``argv`` is the run's recorded command line, ``["manip", "<command>", ...]``; a
    command group's subcommand (``config show``) counts as a positional.
    """
    options: dict[str, Any] = {}
    positionals: list[str] = []
    words = list(argv[2:])
    i = 0
    while i < len(words):
        word = words[i]
        if word.startswith("--") and len(word) > 2:
            name, eq, value = word[2:].partition("=")
            key = name.replace("-", "_")
            if eq:
                options[key] = value
            elif i + 1 < len(words) and not words[i + 1].startswith("-"):
                options[key] = words[i + 1]
                i += 1
            else:
                options[key] = True
        elif not word.startswith("-"):
            positionals.append(word)
        i += 1
    return options, positionals


@dataclass
class LoadedRun:
    """A run with its parameters, its kind and the trials that passed the filters."""

    run: Run
    kind: str
    params: dict[str, Any]
    trials: list[dict]
    indices: list[int] = field(default_factory=list)  # trial indices of ``trials``
    filtered_out: int = 0

    @property
    def name(self) -> str:
        return self.run.path.name

    def flat_trials(self) -> list[dict[str, Any]]:
        return [flatten(t) for t in self.trials]


def run_params(run: Run, arguments: tuple[str, ...] = ()) -> dict[str, Any]:
    """The flat parameters of ``run`` (see the module docstring).

    ``arguments`` names the command's positional arguments (``("object",)``), so a run
    cut short, without a summary, still has them.
    """
    params: dict[str, Any] = flatten(run.config or {})
    options, positionals = argv_options(run.argv)
    for name, value in zip(arguments, positionals, strict=False):
        params[name] = value
    params.update(options)
    for key, value in run.summary.items():
        if isinstance(value, (str, int, float, bool)) or value is None:
            params[key] = value
    params["command"] = run.command
    params["seed"] = run.seed
    params["manip_version"] = run.versions.get("manip", "?")
    return params


def expand(items: list[str], exclude: set[Path] | None = None) -> list[Path]:
    """Run files named by ``items``: files, folders (every ``*.mcap`` below) and globs."""
    exclude = {p.resolve() for p in exclude or set()}
    found: list[Path] = []
    for item in items:
        if GLOB_CHARS & set(item):
            hits = [Path(p) for p in sorted(glob.glob(item, recursive=True))]
            hits = [p for h in hits for p in (sorted(h.rglob("*.mcap")) if h.is_dir() else [h])]
            if not hits:
                raise BadInput(f"no file matches '{item}'", "check the pattern, e.g. 'runs/*.mcap'")
            found.extend(hits)
        else:
            path = Path(item)
            if path.is_dir():
                hits = sorted(path.rglob("*.mcap"))
                if not hits:
                    raise BadInput(f"{path} holds no run files (*.mcap)", "give a runs folder")
                found.extend(hits)
            elif path.exists():
                found.append(path)
            else:
                raise BadInput(f"{path} does not exist", "give run files, folders or globs")
    out: list[Path] = []
    seen: set[Path] = set()
    for path in found:
        key = path.resolve()
        if key not in seen and key not in exclude:
            seen.add(key)
            out.append(path)
    return out


# -- --where ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Condition:
    """One ``--where`` term: ``key=value`` or ``key!=value``."""

    key: str
    value: str
    negate: bool = False

    @classmethod
    def parse(cls, text: str) -> Condition:
        key, op, value = text.partition("!=")
        negate = bool(op)
        if not op:
            key, op, value = text.partition("=")
        key = key.strip()
        if not op or not key:
            raise BadInput(f"--where '{text}' is not key=value", "write e.g. --where hand=barrett")
        return cls(key, value.strip(), negate)

    def __str__(self) -> str:
        return f"{self.key}{'!=' if self.negate else '='}{self.value}"

    def test(self, actual: Any) -> bool:
        return matches(actual, self.value) != self.negate


def matches(actual: Any, wanted: str) -> bool:
    """Whether a recorded value equals the text of a ``--where`` value."""
    text = wanted.strip()
    low = text.lower()
    if isinstance(actual, bool):
        return low in (("true", "1", "yes", "on") if actual else ("false", "0", "no", "off"))
    if actual is None:
        return low in ("none", "null", "")
    if isinstance(actual, (int, float)):
        try:
            return math.isclose(float(actual), float(text), rel_tol=1e-9, abs_tol=1e-12)
        except ValueError:
            return False
    if isinstance(actual, list):
        import json

        return json.dumps(actual, separators=(",", ":")) == text.replace(" ", "") or text in [
            str(a) for a in actual
        ]
    return str(actual) == text


def _resolve(keys, key: str) -> tuple[bool, str]:
    """``key`` itself if in ``keys``, or the one dotted key that ends with ``.key``."""
    if key in keys:
        return True, key
    tails = [k for k in keys if k.endswith("." + key)]
    if len(tails) == 1:
        return True, tails[0]
    return False, ""


def _lookup(flat: dict[str, Any], key: str) -> tuple[bool, Any]:
    """``flat[key]``, or the one entry whose dotted key ends with ``.key``."""
    found, name = _resolve(flat, key)
    return (True, flat[name]) if found else (False, None)


def apply_where(runs: list[LoadedRun], conditions: list[Condition]) -> list[LoadedRun]:
    """Keep the runs whose parameters match and, in them, the trials whose fields match.

    A term whose key is a run parameter filters runs; otherwise it filters trials, and
    a run none of whose trials has the key is dropped. A key that no run and no trial
    has is a ``BadInput`` (most likely a typo).
    """
    used: set[str] = set()
    kept: list[LoadedRun] = []
    for lr in runs:
        ok = True
        for cond in conditions:
            found, value = _lookup(lr.params, cond.key)
            if found:
                used.add(cond.key)
                if not cond.test(value):
                    ok = False
                    break
                continue
            flats = lr.flat_trials()
            keep_trials, keep_idx, any_has = [], [], False
            for trial, flat, idx in zip(lr.trials, flats, lr.indices, strict=True):
                has, value = _lookup(flat, cond.key)
                any_has = any_has or has
                if has and cond.test(value):
                    keep_trials.append(trial)
                    keep_idx.append(idx)
            if any_has:
                used.add(cond.key)
            if not keep_trials:
                ok = False
                break
            lr.filtered_out += len(lr.trials) - len(keep_trials)
            lr.trials, lr.indices = keep_trials, keep_idx
        if ok:
            kept.append(lr)
    unused = [c.key for c in conditions if c.key not in used]
    if unused:
        keys = sorted({k.rsplit(".", 1)[-1] for lr in runs[:1] for k in lr.params})[:12]
        raise BadInput(
            f"--where {unused[0]}: no run has a parameter or trial field of that name",
            "run parameters include " + ", ".join(keys),
        )
    return kept


def load_runs(
    items: list[str],
    where: list[str] | None = None,
    *,
    exclude: set[Path] | None = None,
    attachments: bool = False,
) -> list[LoadedRun]:
    """Read every run named by ``items``, recognise its kind and apply ``where``.

    Runs of ``manip analyse`` itself are skipped when there are others.
    """
    from manipcli.analysis.kinds import kind_for

    conditions = [Condition.parse(w) for w in where or []]
    runs: list[LoadedRun] = []
    for path in expand(items, exclude):
        run = read_run(path, attachments=attachments)
        kind = kind_for(run)
        trials = run.trials
        indices = sorted({m.data["index"] for m in run.messages if m.topic == "/manip/trials"})
        runs.append(LoadedRun(run, kind.name, run_params(run, kind.arguments), trials, indices))
    # analyse's own runs record analyses, not results: skip them unless they are all there is
    runs = [lr for lr in runs if lr.run.command != "analyse"] or runs
    return apply_where(runs, conditions) if conditions else runs
