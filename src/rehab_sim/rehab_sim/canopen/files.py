"""Where the CANopen driver's files live, and loading a hardware description from disk."""

from __future__ import annotations

from pathlib import Path

import yaml

from rehab_sim.core.robots import RobotSpec

from .core.hardware import Hardware, HardwareError, parse_hardware

__all__ = ['config_dir', 'eds_dir', 'hardware_path', 'load_hardware']


def config_dir() -> Path:
    """The shipped hardware descriptions (``<robot>.yaml``)."""
    return Path(__file__).resolve().parent / 'config'


def eds_dir() -> Path:
    """The shipped EDS files."""
    return Path(__file__).resolve().parent / 'eds'


def hardware_path(name: str) -> Path:
    """A path, or the name of a shipped description (``elbow`` -> config/elbow.yaml)."""
    p = Path(name)
    if p.suffix in ('.yaml', '.yml') or len(p.parts) > 1:
        return p
    return config_dir() / f'{name}.yaml'


def load_hardware(name: str, robot: RobotSpec, control_rate: float | None = None) -> Hardware:
    """Read and validate a hardware description (HardwareError on any problem)."""
    path = hardware_path(name)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        shipped = ', '.join(sorted(p.stem for p in config_dir().glob('*.yaml')))
        raise HardwareError(str(path), [f'<file>: cannot read it ({exc.strerror}); shipped '
                                        f'descriptions: {shipped}']) from None
    except yaml.YAMLError as exc:
        raise HardwareError(str(path), [f'<file>: not valid YAML: {exc}']) from None
    return parse_hardware(data, robot, source=str(path), base_dir=path.parent,
                          eds_dirs=(eds_dir(),), control_rate=control_rate)
