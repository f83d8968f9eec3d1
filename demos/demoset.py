"""Demo sets on disk: one ``.npz`` file per participant and layout, read by the trainer.

Format ``navstudy-demoset`` version 1 — a NumPy ``.npz`` archive (``numpy.load``) with:

=================  ==============  =========================================================
key                shape, dtype    meaning
=================  ==============  =========================================================
``obs``            (T, D) float32  observation before each step (``sim.sensing`` order)
``action``         (T, 2) float32  (v m/s, omega rad/s) commanded
``reward``         (T,) float32    demonstration reward (goal +5 on the last step)
``next_obs``       (T, D) float32  observation after the step
``terminated``     (T,) bool       goal reached (or collision; never in an accepted demo)
``demo``           (T,) int32      index of the stroke (into ``strokes``) per transition
``execution``      (T,) int8       0 = unshifted execution, 1..15 = shifted starts
``strokes``        (S,) str        each kept stroke as its JSON (the participant's drawing)
``summaries``      (S,) str        each stroke's processing summary as JSON
``executed_path``  (P, 3) float64  executed poses (x m, y m, yaw rad) of every stroke's
                                   unshifted execution (0), stroke after stroke (optional)
``executed_demo``  (P,) int32      index of the stroke per pose (with ``executed_path``)
``goal``           (S, 2) float64  each stroke's goal (x, y): the end of its commands (with
                                   ``executed_path``)
``meta``           () str          JSON: format, version, layout, participant,
                                   processing_version, obs_dim, obs_names, n_demos
=================  ==============  =========================================================

The strokes are kept beside the transitions so a demo set can be re-processed when the
processing changes (``processing_version``); the executed paths are kept so that a policy is
measured against the demonstrations it learned from (:meth:`DemoSet.executed`), not against
what today's processing makes of the strokes. Files written before the paths were stored
have no ``executed_path``; they still load, and :meth:`DemoSet.executed` processes their
strokes again. Files are written atomically (temporary file, then rename), so a reader never
sees half a demo set.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from demos.processing import PROCESSING_VERSION, ProcessedDemo, process_stroke
from demos.stroke import Stroke
from demos.transitions import Transitions
from sim.files import atomic_write
from sim.layout import LayoutError, get_layout
from sim.sensing import obs_dim, observation_names

FORMAT = "navstudy-demoset"
VERSION = 1


_ARRAYS = ("obs", "action", "reward", "next_obs", "terminated", "demo", "execution", "strokes",
           "summaries")


_PATH_ARRAYS = ("executed_path", "executed_demo", "goal")  # optional: older files have none of them


class DemoSetError(ValueError):
    """A demo set file is missing, of another format, or inconsistent."""


@dataclass(frozen=True, eq=False)
class ExecutedDemo:
    """One demonstration as the policy learned it: its stroke and its unshifted execution."""

    stroke: Stroke
    path: np.ndarray  # (n + 1, 3) executed poses (x, y, yaw)
    goal: np.ndarray  # (2,) the end of its commands
    min_human_distance_m: float  # of that path, centre to centre


@dataclass(frozen=True, eq=False)
class DemoSet:
    """All kept demonstrations of one participant in one layout."""

    layout: str
    participant: str
    transitions: Transitions
    demo: np.ndarray
    execution: np.ndarray
    strokes: list[Stroke]
    summaries: list[dict]
    processing_version: int = PROCESSING_VERSION
    # each stroke's unshifted execution, (n + 1, 3) poses, and its goal (2,); None where
    # unknown (a demo set read from a file written before they were stored)
    paths: list[np.ndarray] | None = None
    goals: np.ndarray | None = None

    @classmethod
    def from_demos(cls, demos: list[ProcessedDemo], *, participant: str = "") -> DemoSet:
        """Collect processed demos of one layout."""
        if not demos:
            raise DemoSetError("a demo set needs at least one accepted demonstration")
        layouts = {d.stroke.layout for d in demos}
        if len(layouts) != 1:
            raise DemoSetError(f"a demo set holds one layout; got {sorted(layouts)}")
        return cls(
            layout=layouts.pop(), participant=participant,
            transitions=Transitions.concatenate([d.transitions for d in demos]),
            demo=np.concatenate([np.full(d.transitions.size, i, np.int32)
                                 for i, d in enumerate(demos)]),
            execution=np.concatenate([d.execution.astype(np.int8) for d in demos]),
            strokes=[d.stroke for d in demos], summaries=[d.summary.to_dict() for d in demos],
            paths=[np.asarray(d.path, np.float64) for d in demos],
            goals=np.stack([np.asarray(d.goal, np.float64) for d in demos]))

    @property
    def n_demos(self) -> int:
        return len(self.strokes)

    def executed(self) -> list[ExecutedDemo]:
        """Every demonstration's executed path and goal, as stored with the transitions.

        A demo set without them (a file written before they were stored, or one assembled
        without them) processes its strokes again: today's processing, which differs from the
        one the transitions came from if ``processing_version`` has changed since.
        """
        if self.paths is None or self.goals is None:
            processed = [process_stroke(s) for s in self.strokes]
            return [ExecutedDemo(d.stroke, d.path, d.goal, d.summary.min_human_distance_m)
                    for d in processed]
        return [ExecutedDemo(s, p, g, float(summary["min_human_distance_m"]))
                for s, p, g, summary in zip(self.strokes, self.paths, self.goals,
                                            self.summaries, strict=True)]

    def demos_of_scenario(self, scenario: int) -> list[int]:
        """Indices of the strokes drawn for a scenario."""
        return [i for i, s in enumerate(self.strokes) if s.scenario == scenario]

    def save(self, path: str | Path) -> Path:
        """Write atomically to ``path`` (``.npz``)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        layout = get_layout(self.layout)
        meta = {"format": FORMAT, "version": VERSION, "layout": self.layout,
                "layout_hash": layout.content_hash,
                "participant": self.participant, "processing_version": self.processing_version,
                "obs_dim": obs_dim(layout), "obs_names": observation_names(layout),
                "n_demos": self.n_demos}
        t = self.transitions
        executed = {}
        if self.paths is not None and self.goals is not None:
            executed = {"executed_path": np.concatenate(self.paths).astype(np.float64),
                        "executed_demo": np.concatenate([np.full(len(p), i, np.int32)
                                                     for i, p in enumerate(self.paths)]),
                        "goal": np.asarray(self.goals, np.float64)}
        with atomic_write(path) as f:
            np.savez_compressed(
                f, obs=t.obs, action=t.action, reward=t.reward, next_obs=t.next_obs,
                terminated=t.terminated, demo=self.demo, execution=self.execution,
                strokes=np.array([s.to_json() for s in self.strokes]),
                summaries=np.array([json.dumps(s) for s in self.summaries]),
                meta=np.array(json.dumps(meta)), **executed)
        return path


def load_demoset(path: str | Path) -> DemoSet:
    """Read a demo set, checking format, version and shapes."""
    path = Path(path)
    if not path.is_file():
        raise DemoSetError(f"demo set {path} does not exist")
    try:
        with np.load(path, allow_pickle=False) as z:
            if not hasattr(z, "files"):
                raise ValueError("a single array, not an archive")
            data = {k: z[k] for k in z.files}
    except Exception as err:  # noqa: BLE001 - any unreadable file is the same user error
        raise DemoSetError(f"{path} is not a demo set (.npz): not a NumPy archive ("
                           f"{type(err).__name__})") from None
    try:
        meta = json.loads(str(data["meta"]))
    except (KeyError, json.JSONDecodeError):
        raise DemoSetError(f"{path} is not a {FORMAT} file (no meta)") from None
    if not isinstance(meta, dict):
        raise DemoSetError(f"{path} is not a {FORMAT} file (meta is not an object)")
    if meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise DemoSetError(f"{path}: expected {FORMAT} version {VERSION}, got "
                           f"{meta.get('format')} version {meta.get('version')}")
    missing = sorted(set(_ARRAYS) - set(data))
    if missing:
        raise DemoSetError(f"{path}: missing arrays {', '.join(missing)}")
    try:
        layout = get_layout(meta.get("layout"))
    except LayoutError as err:
        raise DemoSetError(f"{path}: {err}") from None
    # Decision: a demo set recorded before layout hashes were stored (no ``layout_hash``) is
    # accepted as it is; one recorded in another version of the layout file is refused, since
    # its transitions describe walls and scenarios that are no longer there.
    recorded = meta.get("layout_hash")
    if recorded is not None and recorded != layout.content_hash:
        raise DemoSetError(
            f"{path}: recorded in another version of layout {meta['layout']!r} (layout hash "
            f"{str(recorded)[:12]}, the layout file now has {layout.content_hash[:12]}); "
            f"process its strokes again in the current layout, or restore that layout file")
    t = Transitions(data["obs"], data["action"], data["reward"], data["next_obs"],
                    data["terminated"].astype(bool))
    n = t.size
    expected_dim = obs_dim(layout)
    if t.obs.shape != (n, expected_dim) or t.next_obs.shape != (n, expected_dim):
        raise DemoSetError(f"{path}: observations must be (T, {expected_dim}) for layout "
                           f"{meta['layout']!r}, got {t.obs.shape}")
    if len(data["demo"]) != n or len(data["execution"]) != n or t.action.shape != (n, 2):
        raise DemoSetError(f"{path}: per-transition arrays have different lengths")
    strokes = [Stroke.model_validate_json(str(s)) for s in data["strokes"]]
    paths, goals = _executed_paths(path, data, len(strokes))
    return DemoSet(layout=meta["layout"], participant=meta.get("participant", ""),
                   transitions=t, demo=data["demo"], execution=data["execution"],
                   strokes=strokes, summaries=[json.loads(str(s)) for s in data["summaries"]],
                   processing_version=int(meta["processing_version"]), paths=paths,
                   goals=goals)


def _executed_paths(path: Path, data: dict, n_demos: int):
    """The stored paths and goals, or (None, None) for a file written before they were."""
    present = [k for k in _PATH_ARRAYS if k in data]
    if not present:
        return None, None
    if len(present) != len(_PATH_ARRAYS):
        raise DemoSetError(f"{path}: {', '.join(present)} without "
                           f"{', '.join(k for k in _PATH_ARRAYS if k not in present)}")
    poses, which, goals = data["executed_path"], data["executed_demo"], data["goal"]
    if poses.ndim != 2 or poses.shape[1] != 3 or which.shape != (len(poses),) or \
            goals.shape != (n_demos, 2):
        raise DemoSetError(f"{path}: executed paths must be (P, 3) with (P,) stroke indices "
                           f"and goals ({n_demos}, 2), got {poses.shape}, {which.shape}, "
                           f"{goals.shape}")
    paths = [poses[which == i] for i in range(n_demos)]
    if any(len(p) < 2 for p in paths) or np.any(np.diff(which) < 0) or \
            sum(len(p) for p in paths) != len(poses):
        raise DemoSetError(f"{path}: every stroke needs its executed path, in stroke order")
    return paths, goals
