"""
Two "hosts" on one Linux machine: two network namespaces joined by a veth pair.

Used by ``test/test_two_hosts.py`` and ``benchmarks/two_hosts.py`` to run the stack split
across a real network link (its own loopback in each namespace, DDS between them over the
veth only). Needs root (``ip netns``); :func:`netns_unavailable` says why not otherwise.

Rules it keeps (nothing leaves the link it made):

* The two ends of the veth live inside the two namespaces; the machine's own namespace gets
  no interface and no address. The addresses are a private /30 (:data:`SUBNET`) on the veth
  only, no IPv6 link-local address (no neighbour discovery multicast); ``lo`` is brought up
  in each namespace.
* Every node started on a host gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (no
  multicast) and ``ROS_STATIC_PEERS`` = the other end's address (unicast discovery over the
  veth, :meth:`TwoHosts.host_env`).
* Shared memory does not bypass the link: with the LOCALHOST range rmw_fastrtps gives every
  participant a shared-memory and a UDPv4 transport, and Fast DDS uses shared memory only
  with a participant of the same host id (bytes 2-3 of the GUID prefix, a hash of the
  IPv4 addresses the process sees). The two namespaces have different addresses, hence
  different ids, once the veth has carrier: :meth:`TwoHosts.create` waits for it before
  anything starts (without carrier the address is hidden, both sides hash nothing to the
  same id and send each other's data to their own 127.0.0.1). ``test/test_two_hosts.py``
  checks that a link going down partitions the hosts and that the data crossed the veth
  (:meth:`TwoHosts.counters`).
* Names are unique per run (``ehs<pid>a<n>`` / ``ehs<pid>b<n>``), so parallel runs cannot
  collide; on entry the namespaces of this prefix whose process is gone are removed.
* The namespaces (and with them the veth) are always removed: on leaving the context
  manager (also on an exception or Ctrl-C), at interpreter exit (``atexit``) and on SIGTERM
  (turned into ``SystemExit`` while the context is open, when no other handler is set).
"""

import atexit
import ctypes
import json
import os
import re
import shutil
import signal
import subprocess
import time

__all__ = ['CONTROL_SIDE', 'NetnsError', 'PLANT_SIDE', 'SUBNET', 'TwoHosts', 'enter_netns',
           'netns_unavailable', 'remove_stale', 'run_split', 'wait_for_traffic']

PREFIX = 'ehs'
SUBNET = '10.254.0.0/30'
ADDRESSES = ('10.254.0.1', '10.254.0.2')
_CLONE_NEWNET = 0x40000000
_NAME = re.compile(rf'^{PREFIX}(\d+)[ab]\d+$')
_counter = [0]


class NetnsError(OSError):
    """A namespace, link or qdisc command failed (the message has the command and stderr)."""


def _ip(*args, check=True):
    """Run ``ip ARGS``; return stdout, raise :class:`NetnsError` on failure (``check``)."""
    return _run(['ip', *args], check=check)


def _run(argv, check=True):
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=30)
    if check and proc.returncode != 0:
        raise NetnsError(f'{" ".join(argv)}: {proc.stderr.strip() or proc.returncode}')
    return proc.stdout


def netns_unavailable():
    """
    Return why network namespaces cannot be used here, or ``None`` when they can.

    Tries to create and remove a namespace of its own (the only reliable test).
    """
    if os.name != 'posix' or not os.path.isdir('/proc/self/ns'):
        return 'not Linux: no network namespaces'
    if shutil.which('ip') is None or shutil.which('tc') is None:
        return 'iproute2 (ip, tc) is not installed'
    if os.geteuid() != 0:
        return 'network namespaces need root (ip netns add); running as uid ' \
            f'{os.geteuid()}'
    name = f'{PREFIX}{os.getpid()}a999'
    try:
        _ip('netns', 'add', name)
    except (NetnsError, OSError, subprocess.SubprocessError) as exc:
        return f'the machine refuses network namespaces: {exc}'
    _ip('netns', 'del', name, check=False)
    return None


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale():
    """Remove namespaces and veths of this module's prefix whose creating process is gone."""
    names = [line.split()[0] for line in _ip('netns', 'list', check=False).splitlines()
             if line.strip()]
    links = re.findall(r'^\d+: ([^:@]+)', _ip('-o', 'link', 'show', check=False), re.M)
    removed = []
    for kind, found in (('netns', names), ('link', links)):
        for name in found:
            match = _NAME.match(name)
            if match and not _alive(int(match.group(1))):
                _ip(*(('netns', 'del', name) if kind == 'netns' else ('link', 'del', name)),
                    check=False)
                removed.append(name)
    return removed


def enter_netns(name):
    """
    Move the calling process into network namespace ``name`` (``/run/netns/<name>``).

    For a child process's ``preexec_fn``: the node then runs there with the same pid.
    """
    libc = ctypes.CDLL('libc.so.6', use_errno=True)
    fd = os.open(f'/run/netns/{name}', os.O_RDONLY)
    try:
        if libc.setns(fd, _CLONE_NEWNET) != 0:
            err = ctypes.get_errno()
            raise NetnsError(err, f'setns({name}): {os.strerror(err)}')
    finally:
        os.close(fd)


class TwoHosts:
    """
    Two network namespaces, host ``a`` and host ``b``, joined by one veth pair.

    A context manager: ``with TwoHosts() as net:`` creates everything, leaving removes it.

    Parameters
    ----------
    tag : str, optional
        Suffix of the names (default: a counter of this process).

    Attributes
    ----------
    netns : tuple of str
        Namespace names of host a and host b (also the names of their veth ends).
    addresses : tuple of str
        The address of each host on the link (:data:`ADDRESSES`, in :data:`SUBNET`).

    """

    def __init__(self, *, tag=None):
        if tag is None:
            _counter[0] += 1
            tag = str(_counter[0])
        pid = os.getpid()
        self.netns = (f'{PREFIX}{pid}a{tag}', f'{PREFIX}{pid}b{tag}')
        for name in self.netns:
            if not _NAME.match(name) or len(name) > 15:
                raise ValueError(f'namespace/interface name {name!r}: tag must be digits and '
                                 'the name at most 15 characters')
        self.addresses = ADDRESSES
        self.created = False
        self._previous_sigterm = None

    # -- life cycle ---------------------------------------------------------------------------
    def __enter__(self):
        self.create()
        return self

    def __exit__(self, *exc):
        self.remove()
        return False

    def create(self):
        """Remove stale namespaces of this prefix, then create both namespaces and the link."""
        remove_stale()
        a, b = self.netns
        atexit.register(self.remove)
        if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
            try:
                self._previous_sigterm = signal.signal(signal.SIGTERM, _sigterm_exit)
            except ValueError:
                pass        # not the main thread: atexit and the next run's cleanup remain
        self.created = True
        try:
            _ip('netns', 'add', a)
            _ip('netns', 'add', b)
            # created in a, its peer end moved to b: never an interface in the root namespace
            _ip('-n', a, 'link', 'add', a, 'type', 'veth', 'peer', 'name', b, 'netns', b)
            for name, address in zip(self.netns, self.addresses):
                _ip('-n', name, 'link', 'set', 'lo', 'up')
                _ip('-n', name, 'addr', 'add', f'{address}/30', 'dev', name)
                # no IPv6 link-local address: no neighbour discovery or MLD multicast on it
                _ip('-n', name, 'link', 'set', name, 'addrgenmode', 'none')
                _ip('-n', name, 'link', 'set', name, 'up')
            self.wait_link(True)
        except BaseException:
            self.remove()
            raise

    def remove(self):
        """Delete both namespaces (the veth goes with them); safe to call more than once."""
        if not self.created:
            return
        for name in self.netns:
            _ip('netns', 'del', name, check=False)
        self.created = False
        if self._previous_sigterm is not None:
            try:
                signal.signal(signal.SIGTERM, self._previous_sigterm)
            except ValueError:
                pass
            self._previous_sigterm = None
        atexit.unregister(self.remove)

    # -- what runs on a host ----------------------------------------------------------------
    def host_env(self, index):
        """
        Return the DDS environment of a node on host ``index`` (0 = a, 1 = b).

        Loopback discovery range and the other host as static peer.
        """
        return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                'ROS_STATIC_PEERS': self.addresses[1 - index]}

    def hosts_section(self, a_nodes, b_nodes):
        """
        Return an experiment's ``hosts:`` section placing ``a_nodes`` on a, ``b_nodes`` on b.

        See ``ehservo run --help``: each host names its namespace, its address and its nodes.
        """
        section = {}
        for index, (label, nodes) in enumerate((('a', a_nodes), ('b', b_nodes))):
            section[label] = {'netns': self.netns[index], 'address': self.addresses[index],
                              'nodes': list(nodes)}
        return section

    # -- faults on the link -------------------------------------------------------------------
    def set_link(self, up):
        """Bring both veth ends up or down (down: the hosts are partitioned)."""
        for name in self.netns:
            _ip('-n', name, 'link', 'set', name, 'up' if up else 'down')
        self.wait_link(up)

    def link_state(self):
        """Return the operational state of each veth end (``'UP'``, ``'DOWN'``, ...)."""
        return tuple(json.loads(_ip('-n', name, '-j', 'link', 'show', name))[0]['operstate']
                     for name in self.netns)

    def wait_link(self, up, timeout=10.0):
        """
        Wait until both ends are operationally up (or down); raise NetnsError on timeout.

        Before the first node starts this matters: a veth without carrier hides its address
        from Fast DDS, which then derives the same host id (the GUID prefix bytes it takes
        for "same host") in both namespaces and sends to the other side over 127.0.0.1.
        """
        want = 'UP' if up else 'DOWN'
        deadline = time.monotonic() + timeout
        while any(state != want for state in self.link_state()):
            if time.monotonic() > deadline:
                raise NetnsError(f'veth {self.netns} not {want} after {timeout:g} s: '
                                 f'{self.link_state()}')
            time.sleep(0.02)

    def limit_rate(self, rate, *, burst='2kb', latency='100ms'):
        """
        Shape both directions with a token bucket (``tc qdisc ... tbf``).

        ``rate`` as tc reads it (``'8mbit'``); a packet beyond the bucket waits in the
        qdisc (queueing delay) for up to ``latency`` before it is dropped.
        """
        for name in self.netns:
            _run(['tc', '-n', name, 'qdisc', 'replace', 'dev', name, 'root', 'tbf', 'rate',
                  rate, 'burst', burst, 'latency', latency])

    def clear_rate(self):
        """Remove the token bucket from both ends."""
        for name in self.netns:
            _run(['tc', '-n', name, 'qdisc', 'del', 'dev', name, 'root'], check=False)

    def shaping(self):
        """
        Return ``{netns: {'packets', 'drops', 'overlimits', 'backlog'}}`` of each end's root qdisc.

        ``overlimits`` counts the times the token bucket was empty with a packet to send: the
        packets the shaping made wait (queueing delay), or dropped (``drops``).
        """
        out = {}
        for name in self.netns:
            rows = json.loads(_run(['tc', '-n', name, '-s', '-j', 'qdisc', 'show', 'dev',
                                    name]) or '[]')
            root = next((q for q in rows if q.get('root')), {})
            out[name] = {key: int(root.get(key, 0))
                         for key in ('packets', 'drops', 'overlimits', 'backlog')}
        return out

    def counters(self):
        """
        Return ``{netns: {'tx_packets', 'rx_packets', 'tx_bytes', 'rx_bytes'}}`` of each end.

        What crossed the veth: proof that the nodes' traffic went over the link.
        """
        out = {}
        for name in self.netns:
            stats = json.loads(_ip('-n', name, '-j', '-s', 'link', 'show', name))[0]['stats64']
            out[name] = {f'{way}_{key}': stats[way][key]
                         for way in ('tx', 'rx') for key in ('packets', 'bytes')}
        return out


def _sigterm_exit(signum, frame):
    """SIGTERM while namespaces exist: unwind (context managers, atexit) instead of dying."""
    raise SystemExit(128 + signum)


PLANT_SIDE = ('plant_node', 'recorder_node')
CONTROL_SIDE = ('controller_node', 'command_node')


def run_split(data, out, net=None, *, during=None, log=None):
    """
    Run the experiment ``data`` (an ``experiment:`` mapping) with ``ehservo run``'s machinery.

    With ``net`` (a :class:`TwoHosts`), plant and recorder run on host a and controller and
    command node on host b (a ``hosts:`` section is added); without, all on this machine.
    ``during(net)``, if given, runs in a thread while the stack runs (fault injection).
    Returns ``(exit_code, summary)``.
    """
    import threading
    from ehservo_ros.cli.run import Experiment, run_experiment
    data = dict(data)
    if net is not None:
        data['hosts'] = net.hosts_section(PLANT_SIDE, CONTROL_SIDE)
    exp = Experiment(data)
    errors = []

    def guarded():
        try:
            during(net)
        except BaseException as exc:  # noqa: B902 - reported with the run's result
            errors.append(exc)
    helper = threading.Thread(target=guarded, daemon=True) if during else None
    if helper:
        helper.start()
    code, summary = run_experiment(exp, out, log=log or (lambda *a: None))
    if helper:
        helper.join(60)
    if errors:
        raise errors[0]
    return code, summary


def wait_for_traffic(net, *, packets_per_s=300.0, seconds=1.0, timeout=60.0):
    """
    Wait until host a sends ``packets_per_s`` over the veth for ``seconds``: the loop runs.

    At 1 kHz the plant alone sends a joint state per millisecond; discovery sends bursts at
    start-up, hence the sustained rate. Not near 1000: the plant's mean period was 1.1-1.8
    ms in the real-time benchmark runs of 2026-12-20 (``period_mean_us`` of
    benchmarks/realtime.py), and at 700 packets/s the wait once lasted until the end of an
    8 s run of test_two_hosts.py. Discovery alone can reach the rate before the plant's
    first step: wait for that first (``cli.run.plant_stepping``). Raises ``TimeoutError``.
    """
    deadline = time.monotonic() + timeout
    window = 0.25
    last = net.counters()[net.netns[0]]['tx_packets']
    sustained = 0.0
    while time.monotonic() < deadline:
        time.sleep(window)
        now = net.counters()[net.netns[0]]['tx_packets']
        sustained = sustained + window if (now - last) / window >= packets_per_s else 0.0
        last = now
        if sustained >= seconds:
            return
    raise TimeoutError(f'no loop traffic on the veth after {timeout:g} s')
