"""``ros2 topic list|echo|hz|info|pub``."""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType

from .common import (
    CliError,
    absolute_name,
    add_qos_arguments,
    add_spin_time,
    choose_qos,
    cli_node,
    hidden,
    spin_for,
    spin_until,
    topic_types,
)
from .interfaces import (
    InterfaceError,
    get_field,
    get_message,
    message_to_csv,
    message_to_yaml,
    parse_yaml_values,
    set_message_fields,
    to_yaml,
)

DEFAULT_TRUNCATE_LENGTH = 128
DEFAULT_HZ_WINDOW = 10000


def add_arguments(sub: argparse._SubParsersAction) -> None:
    topic = sub.add_parser('topic', help='Various topic related sub-commands',
                           description='Various topic related sub-commands')
    verbs = topic.add_subparsers(title='Commands', dest='verb', metavar='Call `ros2 topic <command> -h` '
                                 'for more detailed usage.')
    topic.set_defaults(main=lambda args: _usage(topic))

    p = verbs.add_parser('list', help='Output a list of available topics')
    add_spin_time(p)
    p.add_argument('-t', '--show-types', action='store_true', help='Additionally show the topic type')
    p.add_argument('-c', '--count-topics', action='store_true', help='Only display the number of topics')
    p.add_argument('--include-hidden-topics', action='store_true', help='Consider hidden topics as well')
    p.set_defaults(main=list_main)

    p = verbs.add_parser('echo', help='Output messages from a topic')
    add_spin_time(p)
    p.add_argument('topic_name', help="Name of the ROS topic to listen to (e.g. '/chatter')")
    p.add_argument('message_type', nargs='?',
                   help="Type of the ROS message (e.g. 'std_msgs/msg/String')")
    add_qos_arguments(p, 'subscribe')
    p.add_argument('--csv', action='store_true',
                   help='Output all recursive fields separated by commas (e.g. for plotting)')
    p.add_argument('--field', type=str, default=None,
                   help='Echo a selected field of a message. Use "." to select sub-fields. '
                        'For example, to echo the position field of a nav_msgs/msg/Odometry '
                        'message: \'ros2 topic echo /odom --field pose.pose.position\'')
    p.add_argument('-f', '--full-length', action='store_true',
                   help='Output all elements for arrays, bytes, and string with a length > '
                        "'--truncate-length', by default they are truncated after "
                        "'--truncate-length' elements with '...'")
    p.add_argument('-l', '--truncate-length', type=int, default=DEFAULT_TRUNCATE_LENGTH,
                   help='The length to truncate arrays, bytes, and string to (default: %(default)s)')
    p.add_argument('--no-arr', action='store_true', help="Don't print array fields of messages")
    p.add_argument('--no-str', action='store_true', help="Don't print string fields of messages")
    p.add_argument('--flow-style', action='store_true', help='Print collections in the block style')
    p.add_argument('--once', action='store_true', help='Print the first message received and then exit')
    p.add_argument('--timeout', type=float, default=None,
                   help='(pantilt extension) give up after this many seconds without the topic/message')
    p.set_defaults(main=echo_main)

    p = verbs.add_parser('hz', help='Print the average publishing rate to screen')
    add_spin_time(p)
    p.add_argument('topic_name', help="Name of the ROS topic to listen to (e.g. '/chatter')")
    p.add_argument('--window', '-w', dest='window_size', type=_positive_int, default=DEFAULT_HZ_WINDOW,
                   help='window size, in # of messages, for calculating rate (default: %(default)s)')
    p.add_argument('--wall-time', action='store_true',
                   help='calculates rate using wall time which can be helpful when clock is not '
                        'published during simulation')
    p.add_argument('--timeout', type=float, default=None,
                   help='(pantilt extension) stop after this many seconds')
    p.set_defaults(main=hz_main)

    p = verbs.add_parser('info', help='Print information about a topic')
    add_spin_time(p)
    p.add_argument('topic_name', help="Name of the ROS topic to get info (e.g. '/chatter')")
    p.add_argument('-v', '--verbose', action='store_true',
                   help='Prints detailed information like the node name, node namespace, topic type, '
                        'GUID and QoS Profile of the publishers and subscribers to this topic')
    p.set_defaults(main=info_main)

    p = verbs.add_parser('pub', help='Publish a message to a topic')
    add_spin_time(p)
    p.add_argument('topic_name', help="Name of the ROS topic to publish to (e.g. '/chatter')")
    p.add_argument('message_type', help="Type of the ROS message (e.g. 'std_msgs/String')")
    p.add_argument('values', nargs='?', default='{}',
                   help='Values to fill the message with in YAML format (e.g. \'data: Hello World\'), '
                        'otherwise the message will be published with default values')
    p.add_argument('-r', '--rate', metavar='N', type=_positive_float, default=1.0,
                   help='Publishing rate in Hz (default: 1)')
    p.add_argument('-p', '--print', metavar='N', type=int, default=1,
                   help='Only print every N-th published message (default: 1)')
    group = p.add_mutually_exclusive_group()
    group.add_argument('-1', '--once', action='store_true', help='Publish one message and exit')
    group.add_argument('-t', '--times', type=_nonnegative_int, default=0,
                       help='Publish this number of times and then exit')
    p.add_argument('-w', '--wait-matching-subscriptions', type=_nonnegative_int, default=None,
                   help='Wait until finding the specified number of matching subscriptions. '
                        'Defaults to 1 when using "-1"/"--once"/"--times", otherwise defaults to 0.')
    p.add_argument('--max-wait-time-secs', type=_positive_float, default=None,
                   help='Maximum time in seconds to wait for matching subscriptions (default: forever)')
    p.add_argument('--keep-alive', metavar='N', type=_nonnegative_float, default=0.1,
                   help='Keep publishing node alive for N seconds after the last msg (default: 0.1)')
    add_qos_arguments(p, 'publish')
    p.set_defaults(main=pub_main)


def _usage(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 0


def _positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f'value must be positive: {text}')
    return value


def _nonnegative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f'value must be non-negative: {text}')
    return value


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'value must be positive: {text}')
    return value


def _nonnegative_float(text: str) -> float:
    value = float(text)
    if not value >= 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'value must be non-negative: {text}')
    return value


# ------------------------------------------------------------------------------------------------ list

def list_main(args: argparse.Namespace) -> int:
    with cli_node(args) as node:
        spin_for(node, args.spin_time)
        topics = sorted((n, t) for n, t in node.get_topic_names_and_types()
                        if args.include_hidden_topics or not hidden(n))
    if args.count_topics:
        print(len(topics))
        return 0
    for name, types in topics:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


# ------------------------------------------------------------------------------------------------ echo

def _wait_for_type(node: Any, topic: str, timeout_s: float | None) -> str:
    """The topic's single type, waiting (with one warning) until a publisher shows it."""
    spin_for(node, 0.1)
    warned = False
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while rclpy.ok():
        types = topic_types(node, topic)
        if types:
            if len(types) > 1:
                raise CliError(f"Cannot echo topic '{topic}', as it contains more than one type: "
                               f"[{', '.join(types)}]")
            return types[0]
        if not warned:
            print(f'WARNING: topic [{topic}] does not appear to be published yet', file=sys.stderr)
            print('Could not determine the type for the passed topic; waiting for a publisher',
                  file=sys.stderr)
            warned = True
        if deadline is not None and time.monotonic() >= deadline:
            raise CliError(f"topic '{topic}': no publisher within {timeout_s:g} s "
                           '(pass the message type to subscribe anyway)')
        rclpy.spin_once(node, timeout_sec=0.1)
    raise KeyboardInterrupt


def echo_main(args: argparse.Namespace) -> int:
    topic = absolute_name(args.topic_name)
    truncate = None if args.full_length else args.truncate_length
    msg_class = get_message(args.message_type) if args.message_type else None
    with cli_node(args) as node:
        if msg_class is None:
            msg_class = get_message(_wait_for_type(node, topic, args.timeout))
        received = []

        def callback(msg: Any) -> None:
            if args.once and received:
                return
            value = msg
            if args.field:
                value = get_field(msg, args.field)
            if args.csv:
                text = message_to_csv(value, truncate_length=truncate, no_arr=args.no_arr,
                                      no_str=args.no_str)
            elif hasattr(value, 'get_fields_and_field_types'):
                text = message_to_yaml(value, truncate_length=truncate, no_arr=args.no_arr,
                                       no_str=args.no_str, flow_style=args.flow_style) + '---'
            else:
                from .interfaces import _to_plain
                plain = _to_plain(value, truncate, args.no_arr, args.no_str)
                body = to_yaml(plain, args.flow_style) if isinstance(plain, list) else f'{plain}\n'
                text = body + '---'
            print(text, flush=True)
            received.append(True)

        qos = choose_qos(node, topic, args)
        node.create_subscription(msg_class, topic, callback, qos)
        spin_until(node, lambda: args.once and bool(received), args.timeout)
        if args.timeout is not None and not received:
            raise CliError(f"topic '{topic}': no message within {args.timeout:g} s")
    return 0


# -------------------------------------------------------------------------------------------------- hz

class RateMeter:
    """Inter-arrival statistics over a sliding window (ros2cli ``topic hz``'s arithmetic)."""

    def __init__(self, window_size: int) -> None:
        self.window_size = window_size
        self.times: list[int] = []   # ns between consecutive messages
        self.msg_t0 = -1
        self.msg_tn = 0
        self.last_printed_tn = 0

    def on_message(self, now_ns: int) -> None:
        if now_ns == 0:
            if self.times:
                print('time has reset, resetting counters')
                self.times = []
            return
        if self.msg_t0 < 0 or self.msg_t0 > now_ns:
            self.msg_t0 = self.msg_tn = now_ns
            self.times = []
        else:
            self.times.append(now_ns - self.msg_tn)
            self.msg_tn = now_ns
        if len(self.times) > self.window_size:
            self.times.pop(0)

    def statistics(self) -> tuple[float, float, float, float, int] | None:
        """(rate Hz, min s, max s, std dev s, window) once a second, else None."""
        if not self.times:
            return None
        if self.last_printed_tn == 0:
            self.last_printed_tn = self.msg_tn
            return None
        if self.msg_tn < self.last_printed_tn + 1_000_000_000:
            return None
        n = len(self.times)
        mean = sum(self.times) / n
        rate = 1e9 / mean if mean > 0 else 0.0
        std_dev = math.sqrt(sum((x - mean) ** 2 for x in self.times) / n)
        self.last_printed_tn = self.msg_tn
        return rate, min(self.times) * 1e-9, max(self.times) * 1e-9, std_dev * 1e-9, n


def format_hz(stats: tuple[float, float, float, float, int]) -> str:
    rate, min_delta, max_delta, std_dev, window = stats
    return (f'average rate: {rate:.3f}\n\tmin: {min_delta:.3f}s max: {max_delta:.3f}s '
            f'std dev: {std_dev:.5f}s window: {window}')


def hz_main(args: argparse.Namespace) -> int:
    topic = absolute_name(args.topic_name)
    with cli_node(args) as node:
        msg_class = get_message(_wait_for_type(node, topic, args.timeout))
        meter = RateMeter(args.window_size)
        clock = Clock(clock_type=ClockType.STEADY_TIME) if args.wall_time else node.get_clock()
        from rclpy.qos import qos_profile_sensor_data
        node.create_subscription(msg_class, topic, lambda _m: meter.on_message(clock.now().nanoseconds),
                                 qos_profile_sensor_data, raw=True)
        deadline = None if args.timeout is None else time.monotonic() + args.timeout
        while rclpy.ok() and (deadline is None or time.monotonic() < deadline):
            rclpy.spin_once(node, timeout_sec=0.1)
            stats = meter.statistics()
            if stats is not None:
                print(format_hz(stats), flush=True)
    return 0


# ------------------------------------------------------------------------------------------------ info

def _endpoint_names_known(node: Any, topic: str) -> bool:
    """True when every endpoint of ``topic`` is attributed to a node (not ``_NODE_NAME_UNKNOWN_``)."""
    infos = [*node.get_publishers_info_by_topic(topic), *node.get_subscriptions_info_by_topic(topic)]
    return all(info.node_name != '_NODE_NAME_UNKNOWN_' for info in infos)


def info_main(args: argparse.Namespace) -> int:
    topic = absolute_name(args.topic_name)
    with cli_node(args) as node:
        # answer as soon as the topic is known (its publishers are what made it known)
        spin_until(node, lambda: topic_types(node, topic) is not None, args.spin_time)
        spin_for(node, 0.1)
        if args.verbose:
            # an endpoint can be discovered before the participant's node names: wait for those too
            spin_until(node, lambda: _endpoint_names_known(node, topic), args.spin_time)
        types = topic_types(node, topic)
        if types is None:
            raise CliError(f"Unknown topic '{topic}'")
        end = '\n\n' if args.verbose else '\n'
        print(f'Type: {types[0] if len(types) == 1 else types}', end=end)
        print(f'Publisher count: {node.count_publishers(topic)}', end=end)
        if args.verbose:
            for info in node.get_publishers_info_by_topic(topic):
                print(info, end=end)
        print(f'Subscription count: {node.count_subscribers(topic)}', end=end)
        if args.verbose:
            for info in node.get_subscriptions_info_by_topic(topic):
                print(info, end=end)
    return 0


# ------------------------------------------------------------------------------------------------- pub

def pub_main(args: argparse.Namespace) -> int:
    topic = absolute_name(args.topic_name)
    msg_class = get_message(args.message_type)
    msg = msg_class()
    try:
        set_message_fields(msg, parse_yaml_values(args.values))
    except InterfaceError as err:
        raise CliError(f'Failed to populate field: {err}') from None
    times = 1 if args.once else args.times
    wait_subs = args.wait_matching_subscriptions
    if wait_subs is None:
        wait_subs = 1 if times else 0
    with cli_node(args) as node:
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        if any([args.qos_profile, args.qos_depth is not None, args.qos_history, args.qos_reliability,
                args.qos_durability]):
            qos = choose_qos(node, '', args)
        else:
            qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
        publisher = node.create_publisher(msg_class, topic, qos)
        if wait_subs:
            print(f'Waiting for at least {wait_subs} matching subscription(s)...')
            if not spin_until(node, lambda: publisher.get_subscription_count() >= wait_subs,
                              args.max_wait_time_secs):
                if not rclpy.ok():
                    return 0
                print(f'Timed out waiting for subscribers: {publisher.get_subscription_count()} '
                      f'matching subscription(s) found', file=sys.stderr)
        print('publisher: beginning loop')
        count = 0
        period = 1.0 / args.rate
        next_time = time.monotonic()
        while rclpy.ok():
            count += 1
            publisher.publish(msg)
            if args.print > 0 and (count - 1) % args.print == 0:
                print(f'publishing #{count}: {msg!r}\n', flush=True)
            if times and count >= times:
                spin_for(node, args.keep_alive)
                break
            next_time += period
            due = next_time
            spin_until(node, lambda due=due: time.monotonic() >= due, None,
                       period_s=max(0.0, min(0.05, due - time.monotonic())))
    return 0
