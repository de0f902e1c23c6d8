"""In-process delivery between the nodes of one process: the rclpy counterpart of rclcpp's intra-process comms.

In a composed deployment (panto_sim.workbench.composed_node) a loop message between two nodes of
the same process still costs a DDS publish, a listener, an executor event and a take (~80-120 us
per message with rclpy, bench/graph.py --timing), although both ends hold Python objects in the
same interpreter. :class:`LocalBus` hands such a message straight to the local subscription's
callback instead, as ``rclcpp`` does for nodes in one component container with
``use_intra_process_comms``:

* every DDS entity stays as it is (``ros2 node list``/``topic info`` and the plant's graph check
  see the same publishers and subscriptions), only the delivery between local ends is shortcut;
* a publisher still publishes on DDS whenever someone outside the process subscribes
  (``get_subscription_count()`` exceeds its local subscriptions): ``ros2 topic echo``, a bag
  recorder, a test. The local subscriptions then receive that DDS copy too; each drops the copy
  of a message it already got in-process (same bytes) and takes everything else from DDS as
  before, e.g. a message a test publishes from outside;
* deliveries are queued, never nested: a callback that publishes (the plant's state starts the
  sensors, which start the estimator, ...) enqueues, and :meth:`deliver` runs the queue in
  publish order, so the call stack stays flat whatever the length of the chain.

Only topics with a local publisher and a local subscription are shortcut, and only those
``topics`` names (the loop's per-step topics); ``/diagnostics`` and the one-shot gain go through
DDS as before. The DDS copies are recognised by their bytes, so the filter needs ``raw=True``
subscriptions, which every loop subscription of the panto nodes is; a typed one would get a
message twice while an outside subscriber makes the publisher use DDS.
"""
import collections

from rclpy.serialization import deserialize_message, serialize_message

from panto_msgs_py.ros_record_feed import SubscriberCount

# A DDS copy that never arrives (an outside subscriber that left meanwhile) must not grow the memory.
_EXPECTED_COPIES_LIMIT = 4096


class _LocalSubscription:
    """One local subscription: its callback for in-process messages, and the filter of its DDS copies."""

    def __init__(self, subscription):
        self.subscription = subscription
        self.callback = subscription.callback
        self.raw = subscription.raw
        self.msg_type = subscription.msg_type
        self.expected_copies = collections.Counter()
        self.order = collections.deque()
        # KEEP_LAST depth, as DDS keeps it: a subscription that falls behind (paced mode under
        # overload) loses its oldest queued messages, not the newest, and the queue stays bounded
        self.depth = subscription.qos_profile.depth or 1
        self.queued = 0
        self.to_skip = 0
        self.dropped = 0
        subscription.callback = self.from_dds

    def expect_copy(self, payload):
        self.expected_copies[payload] += 1
        self.order.append(payload)
        if len(self.order) > _EXPECTED_COPIES_LIMIT:
            self._forget(self.order.popleft())

    def _forget(self, payload):
        left = self.expected_copies[payload] - 1
        if left > 0:
            self.expected_copies[payload] = left
        else:
            self.expected_copies.pop(payload, None)

    def from_dds(self, message):
        """The DDS callback: a copy of an in-process message is dropped, anything else delivered."""
        if self.expected_copies and isinstance(message, bytes) and message in self.expected_copies:
            self._forget(message)
            return
        self.callback(message)

    def convert(self, payload):
        """The payload as this subscription takes it: CDR bytes (raw) or a message object."""
        if self.raw:
            return payload if isinstance(payload, bytes) else serialize_message(payload)
        return deserialize_message(payload, self.msg_type) if isinstance(payload, bytes) else payload


class LocalBus:
    """Queued in-process delivery between the publishers and subscriptions of ``nodes`` on ``topic_names``."""

    def __init__(self, nodes, topic_names):
        wanted = set(topic_names)
        self._queue = collections.deque()
        self.delivered = 0
        self.published_outside = 0
        local = collections.defaultdict(list)
        wrapped = {}                   # one wrapper per subscription, however many local publishers it has
        for node in nodes:
            for subscription in node.subscriptions:
                if _contract_name(subscription.topic_name, node) in wanted:
                    local[subscription.topic_name].append(subscription)
        self.topics = []
        for node in nodes:
            for publisher in node.publishers:
                subscriptions = local.get(publisher.topic_name)
                if subscriptions:
                    self._attach(publisher, [wrapped.setdefault(id(s), _LocalSubscription(s)) for s in subscriptions])
                    self.topics.append(publisher.topic_name)
        self._subscriptions = list(wrapped.values())

    def _attach(self, publisher, subscriptions):
        publish_on_dds = publisher.publish
        queue = self._queue
        local_count = len(subscriptions)
        subscribers = SubscriberCount(publisher)
        bus = self

        def publish(payload):
            outside = subscribers() > local_count
            if outside:
                publish_on_dds(payload)
                bus.published_outside += 1
            for subscription in subscriptions:
                if outside:
                    subscription.expect_copy(payload if isinstance(payload, bytes) else serialize_message(payload))
                if subscription.queued >= subscription.depth:
                    subscription.to_skip += 1           # its oldest queued message goes (FIFO: the next one of it)
                    subscription.dropped += 1
                else:
                    subscription.queued += 1
                queue.append((subscription, payload))

        publisher.publish = publish

    @property
    def pending(self):
        return len(self._queue)

    @property
    def dropped(self):
        """Messages dropped because a subscription's queue was full (its QoS depth), over all subscriptions."""
        return sum(subscription.dropped for subscription in self._subscriptions)

    def deliver(self, budget=None):
        """Run queued deliveries in order (those they enqueue too), at most ``budget`` of them; returns the count."""
        queue = self._queue
        done = 0
        while queue and (budget is None or done < budget):
            subscription, payload = queue.popleft()
            if subscription.to_skip:
                subscription.to_skip -= 1
                continue
            subscription.queued -= 1
            subscription.callback(subscription.convert(payload))
            done += 1
        self.delivered += done
        return done


def _contract_name(resolved, node):
    """``/ns/plant/x`` -> ``plant/x`` for a node in ``/ns``; absolute names (``/clock``) unchanged."""
    namespace = node.get_namespace().rstrip('/')
    if namespace and resolved.startswith(namespace + '/'):
        return resolved[len(namespace) + 1:]
    return resolved.lstrip('/') if resolved.count('/') > 1 else resolved
