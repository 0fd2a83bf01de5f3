"""A small client for a live ELHPlan run over the iceoryx2 0.10 Python
binding, using only the generated mirrors (`elhplan_wire.py`, from
`wire.json`): open a run as an observer and read its services.

    from elhplan_client import Run
    run = Run("transport00-1a2b-3c4d")
    brief = run.latest("brief")
    frame = run.latest("{robot}/sensor", robot=0)
"""

import ctypes

import iceoryx2 as iox2

import elhplan_wire as wire


class ClientError(Exception):
    """A run or service could not be opened, with the reason in words."""


def _service_def(name):
    for s in wire.SERVICES:
        if s["name"] == name:
            return s
    raise ClientError(f"no service {name!r} in wire.json (known: {[s['name'] for s in wire.SERVICES]})")


class Run:
    """One run's bus, joined as an observer (a read-only role of the table)."""

    def __init__(self, run_id, node_name="python-observer"):
        self.run_id = run_id
        config = iox2.config.default()
        prefix = wire.CONFIG_PREFIX.replace("{run_underscored}", run_id.replace("-", "_"))
        config.global_cfg.prefix = iox2.FileName.new(prefix)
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
