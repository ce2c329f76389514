import math, numpy as np
from tests.graph.test_control_closed_loop import run_session
from rehab_interfaces.msg import SessionState
import os
def test_probe(graph, ros):
    mode = int(os.environ.get('PMODE', '1'))
    cp = eval(os.environ.get('PCP', '{}'))
    s = run_session(graph, ros, os.environ.get('PROBOT','elbow'), os.environ.get('PCTRL','free_regressor'), os.environ.get('PPAT','healthy'),
                    eval(os.environ.get('PTRAJ', "{'kind': 'sinusoid', 'amplitude': [1.5], 'completion_time': 4.0}")), mode, controller_params=cp, sim_params=eval(os.environ.get('PSIM','{}')))
    run = s.running()
    e = np.array([r.error for r in run])
    for i in range(0, len(run), 10):
        print(f'{run[i].header.stamp.sec + run[i].header.stamp.nanosec*1e-9:.2f} st={run[i].state} err={np.degrees(e[i]).round(2)} assist={np.round(run[i].assistance_effort,3)} sat={run[i].saturated}')
    print('max', np.degrees(np.max(np.abs(e),axis=0)), 'assist', s.states[-1].assistance_count)
