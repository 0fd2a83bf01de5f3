//! Typed ports over iceoryx2: publishers that stamp sequence numbers,
//! subscribers that read in place, and event wakers and wait points.

use super::BusError;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::fmt::Debug;
use std::time::Duration;

/// A typed publisher that stamps headers and counts sequence numbers.
pub struct Tx<S: Service, T: Debug + ZeroCopySend + 'static> {
    publisher: Publisher<S, T, ()>,
    service: String,
    seq: u64,
}

impl<S: Service, T: Debug + ZeroCopySend + 'static> Tx<S, T> {
    pub(super) fn new(publisher: Publisher<S, T, ()>, service: String) -> Self {
        Tx {
            publisher,
            service,
            seq: 0,
        }
    }
}

impl<S: Service, T: Debug + ZeroCopySend + Default + 'static> Tx<S, T> {
    /// Builds the message in shared memory (no copy of `T` through the stack
    /// beyond the default fill) and sends it. Returns the sequence number used.
    pub fn publish(&mut self, fill: impl FnOnce(&mut T, u64)) -> Result<u64, BusError> {
        let err = |reason: String, service: &str| BusError::Send {
            service: service.to_string(),
            reason,
        };
        let mut sample = self
            .publisher
            .loan()
            .map_err(|e| err(format!("{e:?}"), &self.service))?;
        self.seq += 1;
        fill(sample.payload_mut(), self.seq);
        sample
            .send()
            .map_err(|e| err(format!("{e:?}"), &self.service))?;
        Ok(self.seq)
    }

    /// Sends a copy of a ready value.
    pub fn send(&mut self, value: &T) -> Result<u64, BusError>
    where
        T: Clone,
    {
        self.publish(|slot, _| *slot = value.clone())
    }

    /// Hands the service's history to subscribers that joined since the
    /// last send: iceoryx2 delivers it only when the publisher acts, so a
    /// writer of a latched service that does not repeat its sample (a
    /// relay) calls this now and then for late joiners.
    pub fn serve_late_joiners(&self) -> Result<(), BusError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher
            .update_connections()
            .map_err(|e| BusError::Send {
                service: self.service.clone(),
                reason: format!("{e:?}"),
            })
    }

    /// The next sequence number `publish` will pass.
    pub fn next_seq(&self) -> u64 {
        self.seq + 1
    }

    /// Service name, for logs.
    pub fn service(&self) -> &str {
        &self.service
    }
}

/// A typed subscriber.
pub struct Rx<S: Service, T: Debug + ZeroCopySend + 'static> {
    subscriber: Subscriber<S, T, ()>,
    service: String,
}

impl<S: Service, T: Debug + ZeroCopySend + 'static> Rx<S, T> {
    pub(super) fn new(subscriber: Subscriber<S, T, ()>, service: String) -> Self {
        Rx {
            subscriber,
            service,
        }
    }

    /// Calls `f` on every waiting sample, oldest first, without copying.
    /// Returns how many were seen.
    pub fn drain(&self, mut f: impl FnMut(&T)) -> Result<usize, BusError> {
        let mut n = 0;
        loop {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    f(sample.payload());
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(e) => {
                    return Err(BusError::Receive {
                        service: self.service.clone(),
                        reason: format!("{e:?}"),
                    });
                }
            }
        }
    }

    /// Calls `f` on the oldest waiting sample only.
    pub fn take_one<R>(&self, f: impl FnOnce(&T) -> R) -> Result<Option<R>, BusError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(f(sample.payload()))),
            Ok(None) => Ok(None),
            Err(e) => Err(BusError::Receive {
                service: self.service.clone(),
                reason: format!("{e:?}"),
            }),
        }
    }

    /// Copies out the newest waiting sample, dropping older ones.
    pub fn latest(&self) -> Result<Option<T>, BusError>
    where
        T: Clone,
    {
        let mut last = None;
        self.drain(|m| last = Some(m.clone()))?;
        Ok(last)
    }

    /// Service name, for logs.
    pub fn service(&self) -> &str {
        &self.service
    }
}

/// Wakes listeners of one event service.
pub struct Waker<S: Service> {
    notifier: Notifier<S>,
    service: String,
}

impl<S: Service> Waker<S> {
    pub(super) fn new(notifier: Notifier<S>, service: String) -> Self {
        Waker { notifier, service }
    }

    /// Wakes every listener; failures are reported, never fatal for the caller.
    pub fn wake(&self) -> Result<(), BusError> {
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|e| BusError::Send {
                service: self.service.clone(),
                reason: format!("{e:?}"),
            })
    }
}

/// Blocks until woken.
pub struct WaitPoint<S: Service> {
    listener: Listener<S>,
    service: String,
}

impl<S: Service> WaitPoint<S> {
    pub(super) fn new(listener: Listener<S>, service: String) -> Self {
        WaitPoint { listener, service }
    }

    /// Waits up to `timeout` for a wake-up; `true` if woken. Drains all
    /// pending wake-ups so one wait consumes a burst.
    /// A signal arriving during the wait (EINTR) is a spurious wake-up, not
    /// an error: the caller checks its shutdown flag and waits again.
    ///
    /// A `timeout` under a microsecond only consumes what is pending:
    /// iceoryx2's socket-based `timed_wait` sets `SO_RCVTIMEO` from the
    /// whole microseconds, and zero there means "no timeout": it would
    /// block until the next wake-up (a provider whose frame was due in
    /// 500 ns hung for good once its agents had gone quiet).
    pub fn wait(&self, timeout: Duration) -> Result<bool, BusError> {
        if timeout < Duration::from_micros(1) {
            return self.try_consume();
        }
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(n) => Ok(n > 0),
            Err(ListenerWaitError::InterruptSignal) => Ok(false),
            Err(e) => Err(BusError::Receive {
                service: self.service.clone(),
                reason: format!("{e:?}"),
            }),
        }
    }

    /// Consumes pending wake-ups without blocking; `true` if there were any.
    pub fn try_consume(&self) -> Result<bool, BusError> {
        let n = self
            .listener
            .try_wait(|_| {})
            .map_err(|e| BusError::Receive {
                service: self.service.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(n > 0)
    }
}

impl<S: Service> WaitPoint<S>
where
    Listener<S>: FileDescriptorBased,
{
    /// The descriptor that turns readable on a wake-up (`ipc::Service`: a
    /// unix datagram socket), so one `poll` can wait for it beside a socket
    /// or a serial line. Poll it only: reading or closing it is the
    /// listener's job ([`Self::try_consume`] after it turned readable).
    #[allow(unsafe_code)]
    pub fn raw_fd(&self) -> std::os::fd::RawFd {
        // SAFETY: the descriptor stays open as long as the listener (owned
        // by `self`); the caller only polls it, never closes it.
        unsafe { self.listener.file_descriptor().native_handle() }
    }
}
