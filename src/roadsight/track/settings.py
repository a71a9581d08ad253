"""A tracker settings file: which tracker, its parameters, and per-class thresholds.

``roadsight track fit`` writes one with ``core.config.save_config`` (the thresholds it chose on
training sequences, and the scores behind the choice); ``track run / eval / compare / predict
--tracker-config`` read it.
Layout (YAML)::

    tracker: bytetrack            # or sort
    settings: {lost_buffer: 30}   # every class
    classes:                      # on top of settings, per detection type
      Car: {high_score: 0.5, low_score: 0.5, new_track_score: 0.5}
      Pedestrian: {high_score: 0.4, low_score: 0.3, new_track_score: 0.5}
    fitted: {...}                 # provenance only; never read back into the tracker
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from roadsight.core.config import load_config
from roadsight.core.errors import ConfigError, RoadsightError
from roadsight.track.state import OnlineTracker


@dataclass(frozen=True)
class TrackerSettings:
    """What a settings file holds; see the module docstring."""

    tracker: str = "bytetrack"
    settings: dict[str, Any] = field(default_factory=dict)
    classes: dict[str, dict[str, Any]] = field(default_factory=dict)
    fitted: dict[str, Any] = field(default_factory=dict)

    def with_settings(self, overrides: dict[str, Any]) -> TrackerSettings:
        """These settings with ``overrides`` applied to every class (``--set`` on top)."""
        if not overrides:
            return self
        return replace(self, settings={**self.settings, **overrides},
                       classes={c: {k: v for k, v in s.items() if k not in overrides}
                                for c, s in self.classes.items()})

    def build(self, where: str = "") -> OnlineTracker:
        """The tracker: a plain one, or one per configured class (``per_class``).

        Every parameter name and value is checked here, so a wrong key in the file fails
        before any work, naming the file and the class.
        """
        from roadsight.track.per_class import PerClassTracker
        from roadsight.track.runner import build_tracker

        prefix = f"{where}: " if where else ""
        try:
            fallback = build_tracker(self.tracker, **self.settings)
        except RoadsightError as problem:
            raise ConfigError(f"{prefix}settings: {problem}") from None
        if not self.classes:
            return fallback
        trackers = {}
        for name, own in self.classes.items():
            try:
                trackers[name] = build_tracker(self.tracker, **{**self.settings, **own})
            except RoadsightError as problem:
                raise ConfigError(f"{prefix}classes.{name}: {problem}") from None
        return PerClassTracker(trackers, lambda: build_tracker(self.tracker, **self.settings))


def load_tracker_settings(path: str | Path) -> TrackerSettings:
    """Read and check a settings file; errors name the file and the key."""
    from roadsight.track.runner import TRACKERS

    loaded = load_config(TrackerSettings, path)
    if loaded.tracker not in TRACKERS:
        raise ConfigError(f"{path}: tracker {loaded.tracker!r} is not one of "
                          f"{', '.join(TRACKERS)}")
    loaded.build(where=str(path))
    return loaded

