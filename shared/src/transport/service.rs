//! The iceoryx2 service variant used between the processes.

use super::futex_event::FutexEvent;
use super::pooled_rc::PooledRc;
use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::service::{self, internal::ServiceInternal, ipc};
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use std::fmt::Debug;

/// `ipc::Service` in every mechanism (POSIX shared memory, storage,
/// monitoring), except two: the reference-counted state of its ports and
/// loaned samples lives in [`PooledRc`] blocks, so a loan allocates nothing
/// (`ipc::Service`'s `SingleThreaded` allocates one `Rc` per loan), and its
/// events wake through a futex in shared memory ([`FutexEvent`]) instead of
/// a Unix datagram socket (BENCHMARKS.md, "Wake-up path"). Every process of a
/// run must use it: ports of one variant cannot talk to another's.
#[derive(Debug, Clone)]
pub struct Ipc;

type Base = ipc::Service;

impl service::Service for Ipc {
    type ServiceNameHasher = <Base as service::Service>::ServiceNameHasher;
    type StaticStorage = <Base as service::Service>::StaticStorage;
    type ConfigSerializer = <Base as service::Service>::ConfigSerializer;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        <Base as service::Service>::PersistentDynamicStorage<T>;
    type Bag = <Base as service::Service>::Bag;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        <Base as service::Service>::DynamicStorage<T>;
    type SharedMemory = <Base as service::Service>::SharedMemory;
    type ResizableSharedMemory = <Base as service::Service>::ResizableSharedMemory;
    type Connection = <Base as service::Service>::Connection;
    type Event = FutexEvent;
    type Monitoring = <Base as service::Service>::Monitoring;
    type Reactor = <Base as service::Service>::Reactor;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> = PooledRc<T>;
    type BlackboardMgmt<T: Send + Sync + Debug + ZeroCopySend + 'static> =
        <Base as service::Service>::BlackboardMgmt<T>;
    type BlackboardPayload = <Base as service::Service>::BlackboardPayload;
    type UniqueId = <Base as service::Service>::UniqueId;
}

impl ServiceInternal<Ipc> for Ipc {}
