# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Call a ROS service and get a reply or an error, never a hang.

rclpy leaves a service future pending forever when the server process dies mid-call. The wait
here watches the server's presence in the graph as well: once the server is gone (DDS notices a
killed process when its participant lease runs out, about 18 s with Fast DDS defaults) or the
time-out passes, the pending request is dropped and :class:`CallFailed` says which.
"""

import time

POLL_S = 0.1


class CallFailed(RuntimeError):
    """A service call got no reply: the server went away or the time-out passed."""


def call_service(executor, client, request, timeout_s: float):
    """Send request on client and spin executor until the reply; return the reply.

    Raises CallFailed when the service leaves the graph before replying or after timeout_s.
    """
    if not client.service_is_ready():
        raise CallFailed(f'service {client.service_name} is not available')
    future = client.call_async(request)
    deadline = time.monotonic() + timeout_s
    while not future.done():
        if not client.service_is_ready():
            client.remove_pending_request(future)
            raise CallFailed(f'service {client.service_name} went away before replying (the '
                             'server stopped or crashed); the request may not have finished')
        if time.monotonic() > deadline:
            client.remove_pending_request(future)
            raise CallFailed(f'no reply from {client.service_name} within {timeout_s:g} s')
        executor.spin_once(timeout_sec=POLL_S)
    return future.result()
