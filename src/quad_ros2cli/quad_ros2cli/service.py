"""``ros2 service type | call`` with ros2service's output (ros2cli: ros2service/verb/type.py,
ros2service/verb/call.py)."""
from __future__ import annotations

import argparse
import importlib
import time

from quad_ros2cli.topic import add_discovery_arguments


def add_type_arguments(p) -> None:
    add_discovery_arguments(p)
    p.add_argument("service_name",
                   help="Name of the ROS service to get type (e.g. '/talker/list_parameters')")
    # Also an option of `ros2 service`; SUPPRESS keeps that value when not given here.
    p.add_argument("--include-hidden-services", action="store_true",
                   default=argparse.SUPPRESS, help="Consider hidden services as well")


def add_call_arguments(p) -> None:
    p.add_argument("service_name",
                   help="Name of the ROS service to call to (e.g. '/add_two_ints')")
    p.add_argument("service_type", help="Type of the ROS service (e.g. 'std_srvs/srv/Empty')")
    p.add_argument("values", nargs="?", default="{}",
                   help="Values to fill the service request with in YAML format (e.g. "
                        "'{a: 1, b: 2}'), otherwise the service request will be published "
                        "with default values")
    p.add_argument("-r", "--rate", metavar="N", type=float,
                   help="Repeat the call at a specific rate in Hz")


def get_service(type_name: str):
    """The class of 'pkg/srv/Type' (or 'pkg/Type'); RuntimeError as ros2service words it."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "srv", parts[1]]
    try:
        module = importlib.import_module(".".join(parts[:-1]))
        srv = getattr(module, parts[-1])
    except (AttributeError, ImportError, ValueError, TypeError):
        raise RuntimeError("The passed service type is invalid") from None
    if not (hasattr(srv, "Request") and hasattr(srv, "Response")):
        raise RuntimeError("The passed type is not a service")
    return srv


def service_types(session, name: str, include_hidden: bool):
    from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
    for n, types in session.node.get_service_names_and_types():
        if n == name and (include_hidden or not topic_or_service_is_hidden(n)):
            return types
    return None


def type_main(args):
    from quad_ros2cli.session import Session
    with Session() as s:
        types = s.wait_until(
            lambda: service_types(s, args.service_name, args.include_hidden_services),
            args.spin_time)
    if not types:
        return 1
    print(types[0])
    return 0


def format_request(request) -> str:
    return f"requester: making request: {request!r}\n"


def format_response(response) -> str:
    return f"response:\n{response!r}\n"


RESEND_WAITS = (1.0, 2.0, 4.0)


def call_once(session, client, request):
    """The response to ``request``, waiting as long as it takes (until Ctrl-C).

    A request with no answer within RESEND_WAITS[i] s is sent again (then the last one is
    waited for): a client can see a server before the server's answers can reach it,
    because DDS matches the request and the response topics separately."""
    import math
    for wait in (*RESEND_WAITS, math.inf):
        fut = client.call_async(request)
        session.wait_until(fut.done, wait)
        if fut.done():
            if fut.exception() is not None or fut.result() is None:
                raise RuntimeError(f"Exception while calling service: {fut.exception()!r}")
            return fut.result()
        client.remove_pending_request(fut)
    raise RuntimeError("Exception while calling service: no response")


def call_main(args):
    import yaml

    from quad_ros2cli.convert import set_message_fields
    from quad_ros2cli.session import Session
    if args.rate is not None and args.rate <= 0:
        return "rate must be greater than zero"
    period = 1.0 / args.rate if args.rate else None
    srv = get_service(args.service_type)
    try:
        values = yaml.safe_load(args.values)
    except yaml.YAMLError as e:
        return f"Failed to populate field: the values are not YAML: {e}"
    request = srv.Request()
    try:
        set_message_fields(request, values)
    except Exception as e:  # noqa: BLE001 - any mismatch of the values and the request
        return f"Failed to populate field: {e}"
    with Session() as s:
        client = s.node.create_client(srv, args.service_name)
        if not client.service_is_ready():
            print("waiting for service to become available...")
            s.wait_until(client.service_is_ready, float("inf"))
        while True:
            print(format_request(request))
            last_call = time.monotonic()
            print(format_response(call_once(s, client, request)))
            if period is None:
                return 0
            s.wait_until(lambda: time.monotonic() >= last_call + period, period)
