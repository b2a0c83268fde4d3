"""The files shipped inside the package (platform config, worlds, missions, affordances, training
configs) and where a run's own files go. Every lookup of a shipped file goes through here.

    from dronevla_cli.resources import shipped_mission, default_log_dir
    shipped_mission("survey")        # .../dronevla_cli/resources/missions/survey.yaml
    default_log_dir()                # $DRONEVLA_LOG_DIR, else ./logs

A user's own files are given by path; `dronevla init DIR` copies the shipped ones out for editing.
"""

from __future__ import annotations

import os
import shutil
from importlib.resources import files
from pathlib import Path

LOG_DIR_ENV = "DRONEVLA_LOG_DIR"

# A regular (not zipped) install: the package's resources are plain files with a real path.
RESOURCES_DIR = Path(str(files(__name__)))
CONFIG_DIR = RESOURCES_DIR / "config"
MISSIONS_DIR = RESOURCES_DIR / "missions"
WORLDS_DIR = CONFIG_DIR / "worlds"


def default_config_path() -> Path:
    """The shipped platform config (its `world:` is relative to its own folder)."""
    return CONFIG_DIR / "default.yaml"


def affordances_path() -> Path:
    return CONFIG_DIR / "affordances.yaml"


def train_config_path() -> Path:
    return CONFIG_DIR / "vla" / "train.yaml"


def shipped_world(name: str = "lab") -> Path:
    return WORLDS_DIR / f"{name}.yaml"


def shipped_mission(name: str) -> Path:
    """`name` with or without `.yaml`, e.g. "survey" or "fetch_and_handover.yaml"."""
    return MISSIONS_DIR / (name if name.endswith(".yaml") else f"{name}.yaml")


def shipped_mission_names() -> list[str]:
    return sorted(p.stem for p in MISSIONS_DIR.glob("*.yaml"))


def resolve_shipped(path: Path | str) -> Path:
    """A file named on the command line: the file itself when it exists; else, for a relative path that
    names a shipped file ("config/worlds/lab.yaml", "missions/survey.yaml"), that shipped file, so the
    README's commands work from any folder; otherwise `path` as given, for the loader to report."""
    p = Path(path)
    if p.exists() or p.is_absolute() or ".." in p.parts:
        return p
    shipped = RESOURCES_DIR / p
    return shipped if shipped.is_file() else p


def resolve_mission(path: Path | str) -> Path:
    """As resolve_shipped, and a shipped mission by its bare name ("survey")."""
    p = resolve_shipped(path)
    if not p.exists() and p.parent == Path() and shipped_mission(p.name).is_file():
        return shipped_mission(p.name)
    return p


def default_log_dir() -> Path:
    """Where logs go when neither the command line nor the config names a folder."""
    env = os.environ.get(LOG_DIR_ENV)
    return Path(env) if env else Path.cwd() / "logs"


def resolve_log_dir(option: Path | str | None, config_log_dir: str | None, config_file: Path) -> Path:
    """--log-dir, else $DRONEVLA_LOG_DIR, else the config's `log_dir` (relative to the config file's
    folder), else ./logs."""
    if option is not None:
        return Path(option)
    if os.environ.get(LOG_DIR_ENV) or not config_log_dir:
        return default_log_dir()
    p = Path(config_log_dir).expanduser()
    return p if p.is_absolute() else Path(config_file).resolve().parent / p


class InitError(Exception):
    """`dronevla init` would overwrite a file, or cannot write its folder."""


def copy_shipped(dest: Path) -> list[Path]:
    """Copy config/ and missions/ into `dest` for editing; refuse (InitError, nothing written) if any file
    is already there."""
    dest = Path(dest)
    pairs = [(src, dest / src.relative_to(RESOURCES_DIR))
             for folder in (CONFIG_DIR, MISSIONS_DIR)
             for src in sorted([*folder.rglob("*.yaml"), *folder.rglob("*.json")])]  # the schema the missions name
    there = [d for _, d in pairs if d.exists()]
    if there:
        more = f" (and {len(there) - 1} more)" if len(there) > 1 else ""
        raise InitError(f"{there[0]} already exists{more}; not overwriting: choose an empty folder "
                        f"(dronevla init DIR) or move those files away")  # fmt: skip
    try:
        for src, d in pairs:
            d.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, d)
    except OSError as exc:
        raise InitError(f"cannot write {exc.filename or dest}: {exc.strerror}") from None
    return [d for _, d in pairs]
