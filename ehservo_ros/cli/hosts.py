"""
The ``hosts:`` section of an experiment: which node runs on which host, and its DDS setup.

A host is a label with the nodes placed on it, the address the other hosts reach it at and,
optionally, a network namespace to start its nodes in (two "hosts" on one machine,
:mod:`ehservo_ros.netns`); without ``netns`` its nodes run on this machine as it is. Every
node started on a host gets (docs/interface.md, "Two hosts"):

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: no multicast; nodes of the same host find each
  other over loopback;
* ``ROS_STATIC_PEERS`` = the addresses of the other hosts (``;``-separated): unicast
  discovery of the nodes there;
* the host's ``env`` (more variables for its nodes), applied last.

Without a ``hosts:`` section nothing changes: every node on this machine, loopback only.
"""

from pathlib import Path
import re

from ehservo_ros.core.paramspec import ParameterError

__all__ = ['HOSTS_HELP', 'HostPlacement', 'parse_hosts']

HOSTS_HELP = """\
    hosts:                       # optional: the nodes on several hosts (docs/interface.md)
      rig:                       # a host label of your choice
        nodes: [plant_node, recorder_node]
        address: 10.254.0.1      # where the other hosts reach this one (their static peer)
        netns: ehs_rig           # start these nodes in this network namespace (root);
                                 # omit: on this machine as it is
        env: {}                  # more environment variables for its nodes
      lab: {nodes: [controller_node, command_node], address: 10.254.0.2, netns: ehs_lab}
"""

NODES = ('plant_node', 'controller_node', 'command_node', 'recorder_node')
_KEYS = ('nodes', 'address', 'netns', 'env')
_NETNS = re.compile(r'^[A-Za-z0-9_.-]{1,64}$')
_ADDRESS = re.compile(r'^[A-Za-z0-9_.:%-]{1,253}$')


class HostPlacement:
    """
    A validated ``hosts:`` section.

    Attributes
    ----------
    hosts : dict
        Label -> ``{'nodes': [...], 'address': str, 'netns': str or None, 'env': dict}``.
    node_host : dict
        Node -> label of its host.

    """

    def __init__(self, data):
        if not isinstance(data, dict) or not data:
            raise ParameterError("parameter 'experiment.hosts' must be a mapping of host "
                                 'labels to {nodes, address, netns, env}')
        self.hosts = {}
        self.node_host = {}
        for label, host in data.items():
            self.hosts[str(label)] = self._host(str(label), host)
        addresses = [h['address'] for h in self.hosts.values()]
        if len(set(addresses)) != len(addresses):
            raise ParameterError(f"parameter 'experiment.hosts' has addresses {addresses}: "
                                 'each host needs its own address')

    def _host(self, label, host):
        where = f'experiment.hosts.{label}'
        if not isinstance(host, dict) or set(host) - set(_KEYS):
            raise ParameterError(f'parameter {where!r} must be a mapping with keys '
                                 + ', '.join(_KEYS))
        nodes = host.get('nodes') or []
        if not isinstance(nodes, list) or not nodes:
            raise ParameterError(f"parameter '{where}.nodes' = {nodes!r} is not allowed: a "
                                 'non-empty list of ' + ', '.join(NODES))
        for node in nodes:
            if node not in NODES:
                raise ParameterError(f"parameter '{where}.nodes' has {node!r}: not a node; "
                                     'known: ' + ', '.join(NODES))
            if node in self.node_host:
                raise ParameterError(f"parameter '{where}.nodes': {node} is already on host "
                                     f'{self.node_host[node]!r}')
            self.node_host[node] = label
        address = host.get('address')
        if not isinstance(address, str) or not _ADDRESS.match(address):
            raise ParameterError(f"parameter '{where}.address' = {address!r} is not allowed: "
                                 'an IP address or host name the other hosts reach it at')
        netns = host.get('netns')
        if netns is not None and (not isinstance(netns, str) or not _NETNS.match(netns)):
            raise ParameterError(f"parameter '{where}.netns' = {netns!r} is not allowed: a "
                                 'network namespace name (letters, digits, _ . -) or none')
        env = host.get('env') or {}
        if not isinstance(env, dict) or not all(
                isinstance(k, str) and isinstance(v, (str, int, float)) for k, v in env.items()):
            raise ParameterError(f"parameter '{where}.env' = {env!r} is not allowed: a mapping "
                                 'of environment variable names to values')
        return {'nodes': list(nodes), 'address': address, 'netns': netns,
                'env': {k: str(v) for k, v in env.items()}}

    def check(self, nodes):
        """
        Check that every node about to start has a host and every namespace exists.

        Raises ``ParameterError`` naming the node or namespace.
        """
        for node in nodes:
            if node not in self.node_host:
                raise ParameterError(f"node {node} is on no host of 'experiment.hosts' "
                                     '(hosts: ' + ', '.join(self.hosts) + ')')
        for label, host in self.hosts.items():
            netns = host['netns']
            if netns and not Path(f'/run/netns/{netns}').exists():
                raise ParameterError(f"parameter 'experiment.hosts.{label}.netns' = {netns!r}:"
                                     ' no such network namespace (ip netns add, as root)')

    def for_node(self, node):
        """Return ``(netns, env)`` for ``node``: its namespace (or None) and DDS environment."""
        label = self.node_host[node]
        host = self.hosts[label]
        peers = [h['address'] for name, h in self.hosts.items() if name != label]
        env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': ';'.join(peers)}
        env.update(host['env'])
        return host['netns'], env

    def summary(self):
        """Return the placement for the run's summary: label -> host."""
        return {label: dict(host) for label, host in self.hosts.items()}


def parse_hosts(data):
    """Return a :class:`HostPlacement` for ``data``, or None when there is no section."""
    return None if data is None else HostPlacement(data)
