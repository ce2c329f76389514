"""Every bounded wait of the graph tests, named, in one place (seconds).

Sized for a noisy 2-core CI machine running several node processes: a Python node takes
1-3 s to import rclpy and discover its peers there. Waits end as soon as their condition
holds, so generous bounds cost nothing on a fast machine.
"""

NODE_START = 30.0        # a node process is up and its topics/services are discovered
DISCOVERY = 20.0         # a publisher/subscriber pair has matched
MESSAGE = 10.0           # the next message on a topic that is already flowing
SERVICE_CALL = 10.0      # a service answers once discovered
SHUTDOWN = 10.0          # a node exits after SIGINT before it is killed
SESSION = 240.0          # a shortened protocol run end to end
HANDSHAKE_RESEND = 0.5   # a lock-step test plant repeats its first state this often
SERVICE_RESEND = 2.0     # an idempotent service request is sent again after this long
