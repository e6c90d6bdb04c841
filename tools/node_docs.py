#!/usr/bin/env python3
"""
Print the README's interface tables of every node, read from the nodes themselves.

Each node is built on a private rclpy Context and asked for its parameters (with their
descriptors), publishers, subscriptions and services, so that the README can never drift from
the code: test/test_readme.py checks that README.md holds exactly these tables.

    .venv/bin/python tools/node_docs.py            # print all tables
    .venv/bin/python tools/node_docs.py --write    # rewrite them in README.md
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from pathlib import Path

README = Path(__file__).resolve().parent.parent / 'README.md'
NODES = {
    'simulator': 'ehpf_ros.nodes.simulator:Simulator',
    'planner': 'ehpf_ros.nodes.planner:Planner',
    'optimiser': 'ehpf_ros.nodes.optimiser:Optimiser',
}
# What every rclpy node has; not part of a node's own interface.
COMMON_TOPICS = {'/parameter_events', '/rosout'}
COMMON_PARAMETERS = {'use_sim_time', 'start_type_description_service'}
COMMON_SERVICES = ('describe_parameters', 'get_parameters', 'get_parameter_types',
                   'list_parameters', 'set_parameters', 'set_parameters_atomically',
                   'get_type_description')
NAMESPACE = '/ns'


def _type_name(msg_type) -> str:
    module = msg_type.__module__.split('.')[0]
    kind = msg_type.__module__.split('.')[1].lstrip('_')
    return f'{module}/{kind}/{msg_type.__name__}'


def _relative(name: str, node_name: str) -> str:
    if name.startswith(f'{NAMESPACE}/{node_name}/'):
        return '~/' + name[len(f'{NAMESPACE}/{node_name}/'):]
    if name.startswith(NAMESPACE + '/'):
        return name[len(NAMESPACE) + 1:]
    return name


def _range(descriptor) -> str:
    if descriptor.floating_point_range:
        r = descriptor.floating_point_range[0]
        return f'{r.from_value:g} .. {r.to_value:g}'
    if descriptor.integer_range:
        r = descriptor.integer_range[0]
        return f'{r.from_value} .. {r.to_value}'
    return ''


def _cell(text) -> str:
    return str(text).replace('|', '\\|')


def node_tables(node_name: str, class_path: str) -> str:
    """Return the markdown tables (topics, services, parameters) of one node."""
    import rclpy
    from rclpy.context import Context

    module_name, class_name = class_path.split(':')
    node_class = getattr(importlib.import_module(module_name), class_name)
    context = Context()
    rclpy.init(context=context, args=['--ros-args', '--disable-rosout-logs'])
    try:
        node = node_class(context=context, namespace=NAMESPACE)
        try:
            rows = []
            for pub in node.publishers:
                if pub.topic_name not in COMMON_TOPICS:
                    rows.append(('publishes', _relative(pub.topic_name, node_name),
                                 _type_name(pub.msg_type)))
            for sub in node.subscriptions:
                if sub.topic_name not in COMMON_TOPICS:
                    rows.append(('subscribes', _relative(sub.topic_name, node_name),
                                 _type_name(sub.msg_type)))
            for srv in node.services:
                if srv.srv_name.rsplit('/', 1)[-1] not in COMMON_SERVICES:
                    rows.append(('serves', _relative(srv.srv_name, node_name),
                                 _type_name(srv.srv_type)))
            for client in node.clients:
                rows.append(('calls', _relative(client.srv_name, node_name),
                             _type_name(client.srv_type)))
            lines = [f'<!-- BEGIN {node_name} interface (tools/node_docs.py) -->',
                     '| | name | type |', '|---|---|---|']
            lines += [f'| {kind} | `{name}` | {kind_type} |' for kind, name, kind_type in rows]
            lines += ['', '| parameter | type | default | range | description |',
                      '|---|---|---|---|---|']
            for name in sorted(node._parameters):
                if name in COMMON_PARAMETERS:
                    continue
                parameter = node._parameters[name]
                descriptor = node.describe_parameter(name)
                value = parameter.value
                default = f"'{value}'" if isinstance(value, str) else value
                lines.append(f'| `{name}` | {type(value).__name__} | `{_cell(default)}` | '
                             f'{_range(descriptor)} | {_cell(descriptor.description)} |')
            lines.append(f'<!-- END {node_name} interface -->')
            return '\n'.join(lines)
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def all_tables(names=None) -> dict[str, str]:
    """Return {node name: its tables} for the nodes that exist."""
    out = {}
    for node_name, class_path in NODES.items():
        if names and node_name not in names:
            continue
        out[node_name] = node_tables(node_name, class_path)
    return out


def write_readme(tables: dict[str, str]) -> None:
    """Replace each node's tables between its markers in README.md."""
    text = README.read_text()
    for node_name, table in tables.items():
        pattern = re.compile(rf'<!-- BEGIN {node_name} interface .*?<!-- END {node_name} '
                             r'interface -->', re.S)
        if not pattern.search(text):
            raise SystemExit(f'README.md has no markers for {node_name}')
        text = pattern.sub(lambda _: table, text)
    README.write_text(text)


def main(argv=None) -> int:
    """Print or write the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--write', action='store_true', help='rewrite them in README.md')
    parser.add_argument('nodes', nargs='*', help='only these nodes')
    args = parser.parse_args(argv)
    tables = all_tables(args.nodes)
    if args.write:
        write_readme(tables)
    else:
        print('\n\n'.join(tables.values()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
