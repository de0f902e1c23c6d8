"""Is anybody already publishing our loop topics on this ROS domain?

Two graphs on one ``ROS_DOMAIN_ID`` mix their messages: one run records the other's plant, the
other waits forever at step 1. A run therefore probes its domain first:

    python -m panto_msgs_py.ros_graph_probe --topics plant/pantograph_state,controller/actuator_force --wait 1.0

exits 0 when nobody publishes any of the topics on the current ``ROS_DOMAIN_ID`` within ``--wait``
seconds of discovery, 1 when somebody does (one line on stdout: the taken topics and their
publishers' nodes), 2 on bad arguments. The probe's own node publishes none of them.

``--until-published`` inverts the question: exit 0 as soon as every topic has a publisher, 1 when
one has none after ``--wait`` s, or as soon as the process ``--while-alive PID`` has exited (a
script starts the other nodes only once the plant has accepted its parameters and created its
publishers, so a refused parameter is the only line printed).
"""
import argparse
import os
import sys
import time

import rclpy

from panto_msgs_py.errors import EXIT_BAD_INPUT

EXIT_FREE = 0
EXIT_TAKEN = 1


def _absolute(topic):
    return topic if topic.startswith('/') else '/' + topic


def find_publishers(node, topics, wait_s, name_wait_s=0.5):
    """{topic: [publisher node names]} of the ``topics`` seen within ``wait_s`` s.

    Returns soon after one is seen: the publishers' node names arrive with ``ros_discovery_info``
    a little after the endpoints, so up to ``name_wait_s`` more is spent to name them.
    """
    deadline = time.monotonic() + wait_s
    named_by = None
    while True:
        taken = {}
        for topic in topics:
            infos = node.get_publishers_info_by_topic(_absolute(topic))
            if infos:
                taken[topic] = sorted({_node_name(info) for info in infos})
        now = time.monotonic()
        if taken and named_by is None:
            named_by = now + name_wait_s
        unnamed = any(UNKNOWN_NODE in names for names in taken.values())
        if (taken and (not unnamed or now >= named_by)) or (not taken and now >= deadline):
            return taken
        time.sleep(0.05)


UNKNOWN_NODE = 'an unnamed node'


def _node_name(info):
    if info.node_name == '_NODE_NAME_UNKNOWN_':
        return UNKNOWN_NODE
    return f'{info.node_namespace.rstrip("/")}/{info.node_name}'


def wait_for_publishers(node, topics, wait_s, while_alive=None):
    """True once every topic has a publisher; False after ``wait_s`` s or once process ``while_alive`` is gone."""
    deadline = time.monotonic() + wait_s
    while True:
        if all(node.get_publishers_info_by_topic(_absolute(topic)) for topic in topics):
            return True
        if time.monotonic() >= deadline or (while_alive is not None and not _process_alive(while_alive)):
            return False
        time.sleep(0.05)


def _process_alive(pid):
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii') as stream:
            return stream.read().rsplit(')', 1)[1].split()[0] != 'Z'     # a zombie has exited
    except (OSError, IndexError):
        return False


def main(argv=None):
    parser = argparse.ArgumentParser(prog='ros_graph_probe', description=__doc__.split('\n\n')[0])
    parser.add_argument('--topics', required=True, help='comma-separated topic names')
    parser.add_argument('--wait', type=float, default=1.0, help='discovery time in s (default 1.0)')
    parser.add_argument('--until-published', action='store_true',
                        help='exit 0 once every topic has a publisher, 1 if not within --wait s')
    parser.add_argument('--while-alive', type=int, default=None, metavar='PID',
                        help='with --until-published: give up as soon as process PID has exited')
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:
        return EXIT_BAD_INPUT if stop.code else 0
    topics = [name.strip() for name in args.topics.split(',') if name.strip()]
    if not topics or not 0.0 <= args.wait <= 600.0:
        print('ros_graph_probe: error: --topics must name a topic and --wait lie in [0, 600] s', file=sys.stderr)
        return EXIT_BAD_INPUT
    domain = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    context = rclpy.Context()
    rclpy.init(args=[], context=context, domain_id=domain,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = None
    try:
        node = rclpy.create_node(f'panto_graph_probe_{os.getpid()}', context=context,
                                 start_parameter_services=False, enable_rosout=False)
        if args.until_published:
            return EXIT_FREE if wait_for_publishers(node, topics, args.wait, args.while_alive) else EXIT_TAKEN
        taken = find_publishers(node, topics, args.wait)
    except KeyboardInterrupt:
        return 130
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    if taken:
        listing = '; '.join(f'{topic} (by {", ".join(names)})' for topic, names in taken.items())
        print(f'ROS_DOMAIN_ID={domain}: already published: {listing}')
        return EXIT_TAKEN
    return EXIT_FREE


if __name__ == '__main__':
    sys.exit(main())
