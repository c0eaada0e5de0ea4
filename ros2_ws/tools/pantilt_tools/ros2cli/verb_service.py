"""``ros2 service list|call``."""

from __future__ import annotations

import argparse
import time

import rclpy

from .common import CliError, absolute_name, add_spin_time, cli_node, hidden, spin_for, spin_until
from .interfaces import InterfaceError, get_service, parse_yaml_values, set_message_fields


def add_arguments(sub: argparse._SubParsersAction) -> None:
    service = sub.add_parser('service', help='Various service related sub-commands',
                             description='Various service related sub-commands')
    verbs = service.add_subparsers(title='Commands', dest='verb',
                                   metavar='Call `ros2 service <command> -h` for more detailed usage.')
    service.set_defaults(main=lambda args: (service.print_help(), 0)[1])
    p = verbs.add_parser('list', help='Output a list of available services')
    add_spin_time(p)
    p.add_argument('-t', '--show-types', action='store_true', help='Additionally show the service type')
    p.add_argument('-c', '--count-services', action='store_true',
                   help='Only display the number of services discovered')
    p.add_argument('--include-hidden-services', action='store_true', help='Consider hidden services as well')
    p.set_defaults(main=list_main)
    p = verbs.add_parser('call', help='Call a service')
    add_spin_time(p)
    p.add_argument('service_name', help="Name of the ROS service to call to (e.g. '/add_two_ints')")
    p.add_argument('service_type', help="Type of the ROS service (e.g. 'std_srvs/srv/Empty')")
    p.add_argument('values', nargs='?', default='{}',
                   help='Values to fill the service request with in YAML format (e.g. '
                        '"{a: 1, b: 2}"), otherwise the service request will be published with '
                        'default values')
    p.add_argument('-r', '--rate', metavar='N', type=float, default=None,
                   help='Repeat the call at a specific rate in Hz')
    p.add_argument('--timeout', type=float, default=None,
                   help='(pantilt extension) give up after this many seconds waiting for the service '
                        'or its response')
    p.set_defaults(main=call_main)


def list_main(args: argparse.Namespace) -> int:
    with cli_node(args) as node:
        spin_for(node, args.spin_time)
        services = sorted((n, t) for n, t in node.get_service_names_and_types()
                          if args.include_hidden_services or not hidden(n))
    if args.count_services:
        print(len(services))
        return 0
    for name, types in services:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def call_main(args: argparse.Namespace) -> int:
    if args.rate is not None and not args.rate > 0:
        raise CliError(f'the rate must be > 0, got {args.rate}')
    srv_class = get_service(args.service_type)
    request = srv_class.Request()
    try:
        set_message_fields(request, parse_yaml_values(args.values))
    except InterfaceError as err:
        raise CliError(f'Failed to populate field: {err}') from None
    name = absolute_name(args.service_name)
    with cli_node(args) as node:
        client = node.create_client(srv_class, name)
        if not client.service_is_ready():
            print('waiting for service to become available...', flush=True)
            if not spin_until(node, client.service_is_ready, args.timeout):
                if not rclpy.ok():
                    return 0
                raise CliError(f"service '{name}' not available within {args.timeout:g} s")
        while rclpy.ok():
            print(f'requester: making request: {request!r}\n', flush=True)
            future = client.call_async(request)
            if not spin_until(node, future.done, args.timeout):
                if not rclpy.ok():
                    return 0
                raise CliError(f"no response from '{name}' within {args.timeout:g} s")
            if future.exception() is not None:
                raise CliError(f'service call failed: {future.exception()}')
            print(f'response:\n{future.result()!r}\n', flush=True)
            if args.rate is None:
                break
            due = time.monotonic() + 1.0 / args.rate
            spin_until(node, lambda due=due: time.monotonic() >= due, None)
    return 0
