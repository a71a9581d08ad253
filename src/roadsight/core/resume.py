"""What a resumed run may change: one rule for every task's ``train --resume``.

Why: resuming restores the weights, optimizer and RNG of the saved run and continues it bit
for bit; an override that changes the model, the data or the optimisation (a new input size,
another learning rate) would silently train a different run on top of the old weights and
overwrite its ``config.yaml``. So the resolved config of the resumed run is compared with the
one saved in ``checkpoints/last.pt``, and only the keys below may differ.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, TypeVar

from roadsight.core.errors import ConfigError

T = TypeVar("T")

# How long to go on and how often to log, checkpoint and evaluate; where and on how many
# threads to run; how much memory the frame caches may use. None of them changes the result.
SAFE_ON_RESUME = ("loop.steps", "loop.log_every", "loop.checkpoint_every", "loop.eval_every",
                  "device", "threads", "data.cache_mb", "sequences.cache")
RESUME_HELP = ("Continue the run in the run folder bit for bit, from its saved config. Only "
               + ", ".join(SAFE_ON_RESUME) + " (and --steps, --device) may change; any "
               "override of the model, data or optimisation is refused.")


def _last(run_dir: str | Path) -> Path:
    return Path(run_dir) / "checkpoints" / "last.pt"


def saved_config(run_dir: str | Path) -> dict[str, Any] | None:
    """The config saved with the run's last checkpoint, or None when there is none yet."""
    from roadsight.core.checkpoint import peek_checkpoint

    last = _last(run_dir)
    return peek_checkpoint(last)["config"] if last.is_file() else None


def resume_base(run_dir: str | Path, cls: type[T], default: T) -> T:
    """The config a resumed run starts from: the saved one (its fields of ``cls``; tasks
    save extra keys beside them, e.g. the video run its detector's config), else ``default``."""
    from roadsight.core.config import config_from_dict

    saved = saved_config(run_dir)
    if saved is None:
        return default
    names = {f.name for f in dataclasses.fields(cls)}
    return config_from_dict(cls, {k: v for k, v in saved.items() if k in names},
                            where=str(_last(run_dir)))


def _changed(old: Any, new: Any, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two plain config dicts."""
    if isinstance(old, dict) and isinstance(new, dict):
        keys = list(old) + [k for k in new if k not in old]
        return [key for k in keys
                for key in _changed(old.get(k), new.get(k), f"{prefix}{k}.")]
    return [prefix.rstrip(".")] if old != new else []


def check_resume(run_dir: str | Path, config: dict[str, Any]) -> None:
    """Refuse, before any work, a resume whose config differs from the saved run's outside
    ``SAFE_ON_RESUME`` (one line listing the refused keys with old and new values)."""
    saved = saved_config(run_dir)
    if saved is None:
        return  # nothing to resume: the trainer says so
    refused = [k for k in _changed(saved, config) if k not in SAFE_ON_RESUME]
    if refused:
        def value(tree: Any, key: str) -> Any:
            for part in key.split("."):
                tree = tree.get(part) if isinstance(tree, dict) else None
            return tree

        changes = "; ".join(f"{k}: {value(saved, k)!r} -> {value(config, k)!r}"
                            for k in refused)
        raise ConfigError(f"{run_dir}: --resume refuses changes to the model, data or "
                          f"optimisation of the saved run ({changes}); only "
                          f"{', '.join(SAFE_ON_RESUME)} may change (start a new run with "
                          f"another --out for the rest)")
