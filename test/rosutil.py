"""
Helpers the multi-process node tests share: a private rclpy context, spinning, test benches.

rclpy and the message packages are imported where they are used, not here: ``conftest.py``
imports this module before it sets the loopback and domain environment.
"""

import time

__all__ = ['Children', 'held', 'Peer', 'PlantBench', 'private_node', 'spin_until', 'Watcher']


def spin_until(executor, cond, timeout, period=0.02):
    """Spin until ``cond()`` holds or ``timeout`` [s] passes; return ``cond()``."""
    deadline = time.monotonic() + timeout
    while not cond() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=period)
    return cond()


def held(closable):
    """
    Yield ``closable`` and close it afterwards.

    A generator, for use as the body of a pytest fixture.
    """
    try:
        yield closable
    finally:
        closable.close()


def private_node(name):
    """
    Yield ``(node, executor)`` in a private rclpy context; clean up afterwards.

    A generator, for use as the body of a pytest fixture.
    """
    peer = Peer(name)
    try:
        yield peer.node, peer.executor
    finally:
        peer.close()


class Children(list):
    """
    The child processes of one test, in the order started; :meth:`close` stops each.

    Parameters
    ----------
    stop : callable
        ``stop(proc)`` ends one child.
    start : callable, optional
        ``start(*args, **kwargs)`` returns a new child; used by :meth:`start`.

    """

    def __init__(self, stop, start=None):
        super().__init__()
        self._stop, self._start = stop, start

    def start(self, *args, **kwargs):
        """Start a child with the ``start`` given to the constructor; keep and return it."""
        proc = self._start(*args, **kwargs)
        self.append(proc)
        return proc

    def close(self):
        """Stop every child."""
        for proc in self:
            self._stop(proc)


class Peer:
    """
    A test-side node in a private rclpy context with its own executor.

    Parameters
    ----------
    name : str
        The node's name.
    diagnostics : bool
        Collect ``/diagnostics`` in :attr:`diagnostics`: per status name, the list of
        ``(level, message, values)`` received, ``values`` a dict.
    period : float
        How long :meth:`wait_for` waits for work in one spin [s].

    """

    def __init__(self, name, diagnostics=False, period=0.02):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.period = period
        self.diagnostics = {}
        if diagnostics:
            from diagnostic_msgs.msg import DiagnosticArray
            from ehservo_ros.nodes.common import data_qos
            self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                          data_qos())

    def _on_diagnostics(self, msg):
        for st in msg.status:
            self.diagnostics.setdefault(st.name, []).append(
                (st.level, st.message, {kv.key: kv.value for kv in st.values}))

    def last_diag(self, node):
        """Return the values of the newest status of ``ehservo/<node>``, ``{}`` before one."""
        statuses = self.diagnostics.get(f'ehservo/{node}')
        return statuses[-1][2] if statuses else {}

    def record(self, msg_type, topic, then=None):
        """
        Subscribe to ``topic``; return the list that every message received is appended to.

        ``then(msg)``, if given, is called after each append.
        """
        from ehservo_ros.nodes.common import data_qos
        received = []
        if then is None:
            callback = received.append
        else:
            def callback(msg):
                received.append(msg)
                then(msg)
        self.node.create_subscription(msg_type, topic, callback, data_qos())
        return received

    def spin(self, seconds, *, period=0.005):
        """Spin for ``seconds``, waiting at most ``period`` [s] for work at a time."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=period)

    def wait_for(self, cond, timeout, what=None):
        """
        Spin until ``cond()`` holds or ``timeout`` [s] passes; return ``cond()``.

        Given ``what``, a timeout fails the test: 'timed out waiting for <what>'.
        """
        done = spin_until(self.executor, cond, timeout, self.period)
        assert done or what is None, f'timed out waiting for {what}'
        return done

    def call(self, srv_type, service, request, timeout=10.0):
        """Call ``service`` and return the response; fail the test if it does not answer."""
        client = self.node.create_client(srv_type, service)
        assert client.wait_for_service(timeout_sec=timeout), service
        future = client.call_async(request)
        self.wait_for(future.done, timeout, service)
        return future.result()

    def close(self):
        """Shut the executor down, destroy the node and shut the context down."""
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class ThreadedPeer(Peer):
    """A :class:`Peer` whose executor spins in a thread of its own once :meth:`start` ran."""

    def start(self):
        """Spin from now on (create the subscriptions first)."""
        import threading
        self._stop_spin = threading.Event()
        self._thread = threading.Thread(target=self._spin_thread, daemon=True)
        self._thread.start()

    def _spin_thread(self):
        while not self._stop_spin.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        """Stop the spinning thread, then close as a :class:`Peer`."""
        if getattr(self, '_thread', None) is not None:
            self._stop_spin.set()
            self._thread.join(5)
        super().close()


class Watcher(ThreadedPeer):
    """
    Record every joint state, valve command and diagnostics status of a stack (own thread).

    Parameters
    ----------
    transient_local : bool
        Subscribe the data topics transient-local: a watcher matched late still gets every
        sample the publishers keep (the lockstep comparisons need every step).

    Attributes
    ----------
    states, commands : list
        The ``JointState`` and ``Float64`` messages, in arrival order.
    command_times : list
        ``time.monotonic()`` at each command's arrival.
    diags : list
        ``(monotonic time, status name, level, message, values dict)`` per status.

    """

    def __init__(self, *, transient_local=False, name='test_watcher'):
        super().__init__(name)
        from diagnostic_msgs.msg import DiagnosticArray
        from ehservo_ros.nodes.common import data_qos
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64
        self.states, self.commands, self.command_times, self.diags = [], [], [], []
        qos = data_qos(100000, transient_local=transient_local)
        self.node.create_subscription(JointState, '/joint_states', self.states.append, qos)
        self.node.create_subscription(Float64, '/valve_command', self._on_command, qos)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diag,
                                      data_qos(1000))
        self.start()

    def _on_command(self, msg):
        self.command_times.append(time.monotonic())
        self.commands.append(msg)

    def _diag(self, msg):
        for st in msg.status:
            self.diags.append((time.monotonic(), st.name, st.level, st.message,
                               {kv.key: kv.value for kv in st.values}))

    def diag(self, node, since=0.0):
        """Return the diagnostics of ``node`` received after ``since`` (monotonic)."""
        return [d for d in self.diags if d[1] == f'ehservo/{node}' and d[0] >= since]

    def wait(self, cond, timeout, what):
        """Wait until ``cond()``; fail naming ``what`` and the newest diagnostics."""
        deadline = time.monotonic() + timeout
        while not cond():
            assert time.monotonic() < deadline, f'timed out waiting for {what}; {self.last()}'
            time.sleep(0.02)

    def last(self):
        """Return what a failure message needs: the newest diagnostics of every node."""
        newest = {}
        for d in self.diags:
            newest[d[1]] = d
        now = time.monotonic()
        return (f'{len(self.states)} states, {len(self.commands)} commands; newest '
                'diagnostics: ' + '; '.join(f'{name} ({now - d[0]:.1f} s ago): {d[3]} {d[4]}'
                                            for name, d in newest.items()))

    def t_last(self):
        """Return the plant time of the newest joint state [s]."""
        stamp = self.states[-1].header.stamp
        return (stamp.sec * 1_000_000_000 + stamp.nanosec) * 1e-9


class PlantBench(Peer):
    """
    The test process as the controller of a plant_node: joint states in, valve commands out.

    :attr:`states` holds the joint states received, :attr:`diags` the plant_node's
    diagnostics as ``(level, message, values)``, :attr:`cmd` publishes the commands.

    Parameters
    ----------
    name : str
        The node's name.
    answer : bool
        Lockstep: answer every joint state with one command :attr:`u`. Otherwise the
        test commands through :meth:`spin` (a real-time plant).
    period : float
        As for :class:`Peer`.

    """

    def __init__(self, name, answer=False, period=0.02):
        from ehservo_ros.nodes.common import data_qos
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64
        super().__init__(name, diagnostics=True, period=period)
        self._float64 = Float64
        self.u = 0.0
        self.diags = self.diagnostics.setdefault('ehservo/plant_node', [])
        self.cmd = self.node.create_publisher(Float64, '/valve_command', data_qos())
        self.states = self.record(JointState, '/joint_states',
                                  (lambda msg: self.command(self.u)) if answer else None)

    def command(self, value):
        """Publish the valve command ``value`` [V]."""
        self.cmd.publish(self._float64(data=value))

    def spin(self, seconds, command=None, *, period=0.001):
        """Spin for ``seconds``; publish ``command`` every millisecond if given."""
        deadline = time.monotonic() + seconds
        last = 0.0
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=period)
            now = time.monotonic()
            if command is not None and now - last >= 1e-3:
                last = now
                self.command(command)

    def catch_up(self, command=None, timeout=10.0):
        """Spin until the newest joint state received was sampled after this call."""
        from ehservo_ros.nodes.common import ns_from_stamp
        now_ns = time.time_ns()
        deadline = time.monotonic() + timeout
        while not (self.states and ns_from_stamp(self.states[-1].header.stamp) >= now_ns):
            assert time.monotonic() < deadline, 'the test process does not keep up'
            self.spin(0.01, command)

    def fault(self):
        """Return the fault the plant_node last reported, ``None`` before any diagnostics."""
        return self.diags[-1][2]['fault'] if self.diags else None
