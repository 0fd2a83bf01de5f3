"""A small client for a live ELHPlan run over the iceoryx2 0.10 Python
binding, using only the generated mirrors (`elhplan_wire.py`, from
`wire.json`): open a run as an observer and read its services.

    from elhplan_client import Run
    run = Run("transport00-1a2b-3c4d")
    brief = run.latest("brief")
    frame = run.latest("{robot}/sensor", robot=0)
"""

import ctypes
import os
import stat

import iceoryx2 as iox2

import elhplan_wire as wire


class ClientError(Exception):
    """A run or service could not be opened, with the reason in words."""


def _service_def(name):
    for s in wire.SERVICES:
        if s["name"] == name:
            return s
    raise ClientError(f"no service {name!r} in wire.json (known: {[s['name'] for s in wire.SERVICES]})")


def private_umask():
    """Owner-only modes for the files this process creates from here on
    (a umask of 077, for this whole process); returns the umask replaced."""
    old = os.umask(0o077)
    os.umask(old | 0o077)
    return old


BUS_ROOT_ENV = "ELHPLAN_BUS_ROOT"


def bus_root():
    """This user's iceoryx2 root, the same one the Rust side computes
    (`shared_types::bus::bus_root`): `ELHPLAN_BUS_ROOT`, else
    `$XDG_RUNTIME_DIR/elhplan`, else `/tmp/elhplan-<uid>`; every process of a
    run must see the same one (WIRE.md, "Files and permissions")."""
    for value, tail in ((os.environ.get(BUS_ROOT_ENV), None), (os.environ.get("XDG_RUNTIME_DIR"), "elhplan")):
        if value and os.path.isabs(value) and len(value) < 200:
            return os.path.join(value, tail) if tail else value
    return f"/tmp/elhplan-{os.getuid()}"


def ensure_bus_root(root):
    """Creates `root` 0700 when missing and refuses one that is a link,
    another user's, or writable by others (as `ensure_bus_root` in Rust)."""
    os.makedirs(root, mode=0o700, exist_ok=True)
    st = os.lstat(root)
    if not stat.S_ISDIR(st.st_mode):
        raise ClientError(f"the bus root {root} is not a directory (a link or a file); set {BUS_ROOT_ENV}")
    if st.st_uid != os.getuid():
        raise ClientError(
            f"the bus root {root} belongs to uid {st.st_uid}, not to you (uid {os.getuid()}): "
            f"another user created it first; remove it, or set {BUS_ROOT_ENV}"
        )
    mode = st.st_mode & 0o777
    if mode & 0o022:
        raise ClientError(f"the bus root {root} has mode {mode:04o}, which lets other users write in it (needs 0700)")
    if mode & 0o077:
        os.chmod(root, 0o700)


def restrict_run_files(prefix):
    """Tightens this user's files of the run with config prefix `prefix` to
    owner-only; returns how many modes changed.

    The iceoryx2 0.10 wheel sets some of a run's shared files to 0666
    itself, whatever the umask: the run's node counter `*.global_mgmt`
    among them, and a stranger who overwrites it breaks every later node of
    the run (an operator stop included). The Rust side creates its files
    0600/0400; a process on this client does the same by tightening them
    right after its node is made (WIRE.md, "Files and permissions")."""
    changed = 0
    me = os.getuid()
    for root in ("/dev/shm", bus_root()):
        for folder, _dirs, names in os.walk(root):
            for name in names:
                if not name.startswith(prefix):
                    continue
                path = os.path.join(folder, name)
                try:
                    st = os.lstat(path)
                except OSError:
                    continue
                mode = st.st_mode & 0o777
                if st.st_uid == me and stat.S_ISREG(st.st_mode) and mode & 0o077:
                    try:
                        os.chmod(path, mode & 0o700)
                        changed += 1
                    except OSError:
                        pass
    return changed


class Run:
    """One run's bus, joined as an observer (a read-only role of the table)."""

    def __init__(self, run_id, node_name="python-observer"):
        self.run_id = run_id
        private_umask()
        config = iox2.config.default()
        prefix = wire.CONFIG_PREFIX.replace("{run_underscored}", run_id.replace("-", "_"))
        config.global_cfg.prefix = iox2.FileName.new(prefix)
        root = bus_root()
        ensure_bus_root(root)
        config.global_cfg.root_path = iox2.Path.new(root.rstrip("/") + "/")
        try:
            self.node = (
                iox2.NodeBuilder.new()
                .name(iox2.NodeName.new(node_name))
                .config(config)
                .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
                .create(iox2.ServiceType.Ipc)
            )
        except Exception as e:  # the binding raises its own error types
            raise ClientError(f"cannot join run {run_id!r}: {e!r}") from e
        restrict_run_files(prefix)
        self._subscribers = {}

    def service_name(self, name, robot=None):
        """`elhplan/<run>/<name>` with `{robot}` filled in."""
        if "{robot}" in name:
            if robot is None:
                raise ClientError(f"service {name!r} is per robot: pass robot=N")
            name = name.replace("{robot}", f"robot{robot}")
        return wire.SERVICE_NAME.replace("{run}", self.run_id).replace("{name}", name)

    def subscriber(self, name, robot=None):
        """A subscriber on a publish-subscribe service, opened with exactly
        the settings wire.json gives (any other settings are refused)."""
        key = (name, robot)
        if key in self._subscribers:
            return self._subscribers[key]
        sdef = _service_def(name)
        if sdef["kind"] != "publish-subscribe":
            raise ClientError(f"service {name!r} is an event service, not a message service")
        payload = wire.MESSAGES[sdef["payload"]]
        full = self.service_name(name, robot)
        builder = (
            self.node.service_builder(iox2.ServiceName.new(full))
            .publish_subscribe(payload)
            .history_size(sdef["history"])
            .subscriber_max_buffer_size(sdef.get("observer_buffer") or sdef["buffer"])
            .enable_safe_overflow(sdef["safe_overflow"])
            .max_publishers(sdef["max_writers"])
            .max_subscribers(sdef["max_readers"])
            .max_nodes(sdef["max_nodes"])
        )
        try:
            service = builder.open()
            sub = service.subscriber_builder().create()
        except Exception as e:
            raise ClientError(f"cannot open {full!r} ({sdef['payload']}): {e!r}") from e
        self._subscribers[key] = (sub, payload)
        return self._subscribers[key]

    def drain(self, name, robot=None):
        """Every sample waiting on the service, as copies of the mirror type."""
        sub, payload = self.subscriber(name, robot)
        out = []
        while True:
            sample = sub.receive()
            if sample is None:
                return out
            msg = payload()
            ctypes.memmove(ctypes.byref(msg), sample.payload_ptr, ctypes.sizeof(payload))
            sample.delete()
            out.append(msg)

    def latest(self, name, robot=None):
        """The newest waiting sample, or None."""
        got = self.drain(name, robot)
        return got[-1] if got else None
