"""ui_node's parameters: one frozen dataclass (declared with rehab_sim.ros_util)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rehab_sim.core.pseudonym import check_pseudonym
from rehab_ui.core.decimate import MAX_RATE, MIN_RATE

__all__ = ['UiConfig']


def _p(default: Any, description: str, unit: str = '',
       rng: tuple[float, float] | None = None) -> Any:
    meta: dict[str, Any] = {'description': description, 'unit': unit}
    if rng is not None:
        meta['range'] = rng
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class UiConfig:
    """Parameters of ui_node."""

    host: str = _p('127.0.0.1', 'address to listen on; 0.0.0.0 opens the station to the '
                   'lab network (then name the hosts in allowed_hosts)')
    port: int = _p(8080, 'TCP port; 0 = any free port (see port_file)', '', (0, 65535))
    port_file: str = _p('', 'write the bound port to this file once listening')
    allowed_hosts: tuple[str, ...] = _p((), 'host names / addresses besides loopback that '
                                        'the pages may be opened with')
    rate: float = _p(30.0, 'page update rate', 'Hz', (MIN_RATE, MAX_RATE))
    robot: str = _p('', 'robot id; empty = from robot_state')
    secret: str = _p('', 'station secret; empty = read secret_file, else a new random one')
    secret_file: str = _p('', 'file holding the secret (created with a new one if missing)')
    session_dir: str = _p('', 'session folder: its report.html is linked from the console')
    path_dir: str = _p('', 'folder of saved taught paths; empty = <session_dir>/paths or '
                       './paths')
    subject_id: str = _p('', "the subject's pseudonym a console start uses when the console "
                         'names none (rehab_sim.core.pseudonym); empty = the console must')
    plot_window: float = _p(20.0, 'console plot window', 's', (10.0, 30.0))
    command_rate: float = _p(5.0, 'commands per second per client (stops exempt)', 'Hz',
                             (0.1, 100.0))
    command_burst: float = _p(10.0, 'command burst per client', '', (1.0, 1000.0))
    auth_failure_rate: float = _p(0.2, 'refused secrets per second per client before 429',
                                  'Hz', (0.001, 100.0))
    service_timeout: float = _p(5.0, 'wait for a service answer', 's', (0.1, 60.0))
    supervisor_prefix: str = _p('', 'namespace-relative prefix of the supervisor services '
                                '(estop, reset, ...); empty = none')
    trajectory_node: str = _p('trajectory', 'node name of the trajectory node')
    controller_node: str = _p('controller', 'node name of the controller')
    recorder_node: str = _p('recorder', 'node name of the recorder')
    driver_estop: str = _p('driver/estop', "the driver's own e-stop service (std_srvs/Trigger), "
                           'called beside the supervisor when it exists')
    rest_velocity: float = _p(0.05, "supervisor's at-rest bound for reset", 'rad/s | m/s',
                              (1e-6, 10.0))

    def __post_init__(self) -> None:
        if not self.host.strip():
            raise ValueError('host must not be empty')
        if self.subject_id:
            check_pseudonym(self.subject_id)
        for name in ('trajectory_node', 'controller_node', 'recorder_node'):
            if not getattr(self, name).strip():
                raise ValueError(f'{name} must name a node')
