//! The iceoryx2 service type of the iceoryx2 bus: iceoryx2's thread-safe
//! inter-process service (`ipc_threadsafe`) with one change, the event
//! that wakes a receiver. iceoryx2's default for processes is a Unix
//! datagram socket: a system call to send and one to receive for every
//! notification, that is for every message. This one is a counting
//! semaphore in shared memory (`SemaphoreShmCountingBitSet`): a
//! notification is an atomic increment while the receiver is awake and a
//! futex wake when it sleeps. Its timed wait polls (iceoryx2 builds it
//! from try-waits and sleeps on a monotonic clock), so the bus waits
//! without a timeout and wakes its own receivers when it is dropped.

use core::fmt::Debug;

use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::{
    arc_sync_policy, bag, dynamic_storage, event, hash, monitoring, reactor, resizable_shared_memory, serialize,
    shared_memory, static_storage, zero_copy_connection,
};

/// iceoryx2's thread-safe inter-process service, woken by a semaphore.
#[derive(Debug, Clone)]
pub struct WakeService {}

impl iceoryx2::service::Service for WakeService {
    type StaticStorage = static_storage::recommended::Ipc;
    type ConfigSerializer = serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::PersistentIpc<T>;
    type Bag = bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> = dynamic_storage::recommended::Ipc<T>;
    type ServiceNameHasher = hash::recommended::Recommended;
    type SharedMemory = shared_memory::recommended::Ipc<PoolAllocator>;
    type ResizableSharedMemory = resizable_shared_memory::recommended::Ipc<PoolAllocator>;
    type Connection = zero_copy_connection::recommended::Ipc;
    /// The one change from `ipc_threadsafe::Service`.
    type Event = event::SemaphoreShmCountingBitSet;
    type Monitoring = monitoring::recommended::Ipc;
    type Reactor = reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> = arc_sync_policy::mutex_protected::MutexProtected<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<KeyType>;
    type BlackboardPayload = shared_memory::recommended::Ipc<BumpAllocator>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

// the stale-resource clean-up iceoryx2 gives every service (default methods)
impl iceoryx2::service::internal::ServiceInternal<WakeService> for WakeService {}
