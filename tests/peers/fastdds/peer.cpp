// A plain Fast DDS 2.9 participant speaking ROS 2's wire conventions (topic `rt/<name>`, type
// `<pkg>::msg::dds_::<Type>_`, rmw_fastrtps' QoS), used by tests/tests/dds_peers.rs as an
// outside peer of the sononav nodes. Loopback only: UDPv4 on 127.0.0.1, unicast initial peers.
//
//   fastdds_peer DOMAIN watch SECONDS X Y Z QX QY QZ QW
//       subscribes /us/image_raw and /probe/pose, checks every field, publishes the target pose
//       once a pose arrived, prints a summary after SECONDS, then reports when the writers go
//   fastdds_peer DOMAIN talk TOPIC WIDTH HEIGHT RATE_HZ SECONDS READERS
//       once READERS readers matched (at most 20 s), publishes mono8 images
//       frame_id "probe_<seq>", pixel i = (7 i + 13 seq) mod 251
//   fastdds_peer DOMAIN listen TOPIC SECONDS
//       subscribes images, checks those pixels, and reports the latency stamp -> arrival
//   fastdds_peer DOMAIN params NODE NAME...
//       calls NODE's rcl_interfaces/srv/GetParameters as rmw_fastrtps' client does: request on
//       rq<NODE>/get_parametersRequest with related_sample_identity = (its reply reader, SN
//       unknown), reply on rr<NODE>/get_parametersReply matched by that identity
//   fastdds_peer DOMAIN action NAME VIEW MAX_STEPS complete|cancel
//       one AcquireView goal through NAME's send_goal, feedback and get_result (and
//       cancel_goal after the first feedback), as `ros2 action send_goal` on rmw_fastrtps
//
// Output: one JSON object per line on stdout. Exit status 0 unless set-up failed.

#include "rosPubSubTypes.h"

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>

#include <algorithm>
#include <array>
#include <unistd.h>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

using namespace eprosima::fastdds::dds;
namespace rtps = eprosima::fastrtps::rtps;
using Image = sensor_msgs::msg::dds_::Image_;
using PoseStamped = geometry_msgs::msg::dds_::PoseStamped_;

static std::mutex out_mu;

static void emit(const std::string& json) {
    std::lock_guard<std::mutex> g(out_mu);
    std::fputs(json.c_str(), stdout);
    std::fputc('\n', stdout);
    std::fflush(stdout);
}

static int64_t now_ns() {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(
               std::chrono::system_clock::now().time_since_epoch())
        .count();
}

static int64_t stamp_ns(const builtin_interfaces::msg::dds_::Time_& t) {
    return int64_t(t.sec()) * 1000000000LL + int64_t(t.nanosec());
}

static std::string jstr(const std::string& s) {
    std::string o = "\"";
    for (char c : s) {
        if (c == '"' || c == '\\') o += '\\';
        if (static_cast<unsigned char>(c) >= 0x20) o += c;
    }
    return o + "\"";
}

static std::string errors_json(const std::vector<std::string>& errs) {
    std::string o = "[";
    for (size_t i = 0; i < errs.size() && i < 10; ++i) o += (i ? "," : "") + jstr(errs[i]);
    return o + "]";
}

// Latency percentiles in ms, and the count behind them.
static std::string latency_json(std::vector<double> ms) {
    std::ostringstream o;
    if (ms.empty()) return "\"latency_ms\":null";
    std::sort(ms.begin(), ms.end());
    auto q = [&](double p) { return ms[std::min(ms.size() - 1, size_t(p * (ms.size() - 1) + 0.5))]; };
    o << "\"latency_ms\":{\"p50\":" << q(0.5) << ",\"p99\":" << q(0.99) << ",\"max\":" << ms.back()
      << ",\"n\":" << ms.size() << "}";
    return o.str();
}

static std::string guid_str(const rtps::GUID_t& g) {
    std::ostringstream o;
    o << g;
    return o.str();
}

// Reports participants that leave: REMOVED is a clean dispose, DROPPED a lease that ran out.
class ParticipantWatch : public DomainParticipantListener {
public:
    void on_participant_discovery(DomainParticipant*, rtps::ParticipantDiscoveryInfo&& info) override {
        const char* what = nullptr;
        switch (info.status) {
        case rtps::ParticipantDiscoveryInfo::DISCOVERED_PARTICIPANT: what = "discovered"; break;
        case rtps::ParticipantDiscoveryInfo::REMOVED_PARTICIPANT: what = "removed"; break;
        case rtps::ParticipantDiscoveryInfo::DROPPED_PARTICIPANT: what = "dropped"; break;
        default: return;
        }
        emit(std::string("{\"event\":\"participant\",\"status\":\"") + what + "\",\"guid\":" +
             jstr(guid_str(info.info.m_guid)) + ",\"t_ns\":" + std::to_string(now_ns()) + "}");
    }
};

struct Peer {
    DomainParticipant* participant = nullptr;
    Publisher* publisher = nullptr;
    Subscriber* subscriber = nullptr;
    ParticipantWatch watch;

    explicit Peer(int domain) {
        DomainParticipantQos pq;
        pq.name("fastdds_peer");
        pq.transport().use_builtin_transports = false;
        auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
        udp->interfaceWhiteList.push_back("127.0.0.1");
        // Five 64 kB fragments per 300 kB frame: the kernel's default buffer drops most of them.
        if (const char* b = std::getenv("PEER_SOCKET_BUFFER")) {
            udp->receiveBufferSize = uint32_t(std::atoi(b));
            udp->sendBufferSize = uint32_t(std::atoi(b));
        }
        udp->maxInitialPeersRange = 32;
        pq.transport().user_transports.push_back(udp);
        rtps::Locator_t peer;
        peer.kind = LOCATOR_KIND_UDPv4;
        rtps::IPLocator::setIPv4(peer, 127, 0, 0, 1);
        pq.wire_protocol().builtin.initialPeersList.push_back(peer);
        rtps::Locator_t meta;
        meta.kind = LOCATOR_KIND_UDPv4;
        rtps::IPLocator::setIPv4(meta, 127, 0, 0, 1);
        pq.wire_protocol().builtin.metatrafficUnicastLocatorList.push_back(meta);
        pq.wire_protocol().default_unicast_locator_list.push_back(meta);
        StatusMask mask = StatusMask::none();
        participant = DomainParticipantFactory::get_instance()->create_participant(domain, pq, &watch, mask);
        if (!participant) fail("cannot create the participant");
        publisher = participant->create_publisher(PUBLISHER_QOS_DEFAULT);
        subscriber = participant->create_subscriber(SUBSCRIBER_QOS_DEFAULT);
    }

    ~Peer() {
        participant->delete_contained_entities();
        DomainParticipantFactory::get_instance()->delete_participant(participant);
    }

    [[noreturn]] static void fail(const std::string& why) {
        emit("{\"event\":\"error\",\"what\":" + jstr(why) + "}");
        std::exit(2);
    }

    // A ROS name on the wire: `rt` for topics, `rq` / `rr` for a service's requests / replies.
    Topic* topic(const std::string& ros_name, TypeSupport type, const char* prefix = "rt") {
        type.register_type(participant);
        Topic* t = participant->create_topic(prefix + ros_name, type.get_type_name(), TOPIC_QOS_DEFAULT);
        if (!t) fail("cannot create topic " + ros_name);
        return t;
    }
};

// rmw_fastrtps' profiles: sensor data is best effort, the rest reliable; both volatile.
template <class Qos>
static Qos ros_qos(Qos q, bool reliable, int depth) {
    q.reliability().kind = reliable ? RELIABLE_RELIABILITY_QOS : BEST_EFFORT_RELIABILITY_QOS;
    q.durability().kind = VOLATILE_DURABILITY_QOS;
    q.history().kind = KEEP_LAST_HISTORY_QOS;
    q.history().depth = depth;
    q.endpoint().history_memory_policy = rtps::PREALLOCATED_WITH_REALLOC_MEMORY_MODE;
    return q;
}

static DataReaderQos reader_qos(bool reliable, int depth) { return ros_qos(DATAREADER_QOS_DEFAULT, reliable, depth); }
static DataWriterQos writer_qos(bool reliable, int depth) { return ros_qos(DATAWRITER_QOS_DEFAULT, reliable, depth); }

static uint8_t pixel(uint32_t i, uint32_t seq) { return uint8_t((i * 7u + seq * 13u) % 251u); }

// Counts matches and notes when the last matched writer went away.
class MatchWatch : public DataReaderListener {
public:
    std::string name;
    std::atomic<int> matched{0};
    std::atomic<int64_t> gone_ns{0};
    void on_subscription_matched(DataReader*, const SubscriptionMatchedStatus& s) override {
        matched = s.current_count;
        if (s.current_count == 0 && s.current_count_change < 0) {
            gone_ns = now_ns();
            emit("{\"event\":\"unmatched\",\"topic\":" + jstr(name) + ",\"t_ns\":" + std::to_string(now_ns()) + "}");
        }
    }
};

class ImageCheck : public MatchWatch {
public:
    std::mutex mu;
    uint64_t n = 0;
    int64_t first = 0, last = 0, last_arrival = 0;
    std::vector<std::string> errors;
    std::vector<double> latency;
    bool verify_pixels = false;
    uint32_t want_w = 0, want_h = 0;
    std::string want_encoding, want_frame;

    void on_data_available(DataReader* r) override {
        Image m;
        SampleInfo info;
        while (r->take_next_sample(&m, &info) == ReturnCode_t::RETCODE_OK) {
            if (!info.valid_data) continue;
            int64_t arrival = now_ns();
            std::lock_guard<std::mutex> g(mu);
            int64_t s = stamp_ns(m.header().stamp());
            latency.push_back(double(arrival - s) / 1e6);
            std::ostringstream e;
            if (m.encoding() != want_encoding) e << "encoding " << m.encoding() << "; ";
            if (want_w && (m.width() != want_w || m.height() != want_h))
                e << "size " << m.width() << "x" << m.height() << "; ";
            if (m.step() != m.width()) e << "step " << m.step() << " for width " << m.width() << "; ";
            if (m.data().size() != size_t(m.step()) * m.height()) e << "data " << m.data().size() << " bytes; ";
            if (m.is_bigendian() != 0) e << "is_bigendian; ";
            if (!want_frame.empty() && m.header().frame_id() != want_frame) e << "frame_id " << m.header().frame_id() << "; ";
            if (n > 0 && s <= last) e << "stamp not increasing; ";
            if (s <= 0 || std::llabs(arrival - s) > 5000000000LL) e << "stamp " << s << " far from now; ";
            if (verify_pixels) {
                uint32_t seq = 0;
                if (std::sscanf(m.header().frame_id().c_str(), "probe_%u", &seq) != 1) {
                    e << "frame_id " << m.header().frame_id() << "; ";
                } else {
                    for (uint32_t i = 0; i < m.data().size(); ++i)
                        if (m.data()[i] != pixel(i, seq)) {
                            e << "pixel " << i << " of frame " << seq << "; ";
                            break;
                        }
                }
            }
            if (!e.str().empty()) errors.push_back(e.str());
            if (n == 0) first = s;
            last = s;
            last_arrival = arrival;
            ++n;
        }
    }

    bool flowing() {
        std::lock_guard<std::mutex> g(mu);
        return n > 0;
    }

    std::string summary() {
        std::lock_guard<std::mutex> g(mu);
        double rate = n > 1 ? double(n - 1) / (double(last - first) / 1e9) : 0.0;
        std::ostringstream o;
        o << "\"images\":" << n << ",\"rate_hz\":" << rate << ",\"image_errors\":" << errors_json(errors)
          << ",\"image_error_count\":" << errors.size() << "," << latency_json(latency);
        return o.str();
    }
};

class PoseCheck : public MatchWatch {
public:
    std::mutex mu;
    uint64_t n = 0;
    std::vector<std::string> errors;
    PoseStamped target;
    std::atomic<bool> have_pose{false};
    int64_t reached_ns = 0;

    void on_data_available(DataReader* r) override {
        PoseStamped m;
        SampleInfo info;
        while (r->take_next_sample(&m, &info) == ReturnCode_t::RETCODE_OK) {
            if (!info.valid_data) continue;
            std::lock_guard<std::mutex> g(mu);
            const auto& q = m.pose().orientation();
            const auto& p = m.pose().position();
            double norm = std::sqrt(q.x() * q.x() + q.y() * q.y() + q.z() * q.z() + q.w() * q.w());
            std::ostringstream e;
            if (m.header().frame_id() != "lbr_link_0") e << "frame_id " << m.header().frame_id() << "; ";
            if (std::fabs(norm - 1.0) > 1e-9) e << "quaternion norm " << norm << "; ";
            if (!std::isfinite(p.x() + p.y() + p.z())) e << "position not finite; ";
            if (!e.str().empty()) errors.push_back(e.str());
            const auto& tp = target.pose().position();
            const auto& tq = target.pose().orientation();
            double d = std::hypot(p.x() - tp.x(), p.y() - tp.y(), p.z() - tp.z());
            double dot = std::fabs(q.x() * tq.x() + q.y() * tq.y() + q.z() * tq.z() + q.w() * tq.w());
            if (reached_ns == 0 && d < 1e-6 && dot > 1.0 - 1e-9) reached_ns = stamp_ns(m.header().stamp());
            ++n;
            have_pose = true;
        }
    }

    std::string summary() {
        std::lock_guard<std::mutex> g(mu);
        std::ostringstream o;
        o << "\"poses\":" << n << ",\"pose_errors\":" << errors_json(errors) << ",\"pose_error_count\":" << errors.size()
          << ",\"reached_target\":" << (reached_ns ? "true" : "false");
        return o.str();
    }
};

static void sleep_s(double s) { std::this_thread::sleep_for(std::chrono::duration<double>(s)); }

static int watch(Peer& peer, double seconds, const double* target) {
    Topic* img_t = peer.topic("/us/image_raw", TypeSupport(new sensor_msgs::msg::dds_::Image_PubSubType()));
    Topic* pose_t = peer.topic("/probe/pose", TypeSupport(new geometry_msgs::msg::dds_::PoseStamped_PubSubType()));
    Topic* target_t =
        peer.topic("/probe/target_pose", TypeSupport(new geometry_msgs::msg::dds_::PoseStamped_PubSubType()));
    ImageCheck images;
    images.name = "/us/image_raw";
    images.want_w = 150;
    images.want_h = 150;
    images.want_encoding = "mono8";
    images.want_frame = "probe";
    PoseCheck poses;
    poses.name = "/probe/pose";
    auto& tp = poses.target.pose();
    tp.position().x(target[0]);
    tp.position().y(target[1]);
    tp.position().z(target[2]);
    tp.orientation().x(target[3]);
    tp.orientation().y(target[4]);
    tp.orientation().z(target[5]);
    tp.orientation().w(target[6]);
    poses.target.header().frame_id("lbr_link_0");
    DataReader* ri = peer.subscriber->create_datareader(img_t, reader_qos(false, 5), &images);
    DataReader* rp = peer.subscriber->create_datareader(pose_t, reader_qos(true, 10), &poses);
    DataWriter* wt = peer.publisher->create_datawriter(target_t, writer_qos(true, 10));
    if (!ri || !rp || !wt) Peer::fail("cannot create the readers and the writer");

    // The window opens once both streams flow: discovery can take a few seconds on a loaded
    // machine (a lost SEDP sample waits for the next heartbeat), and that is not what is measured.
    auto since = [](std::chrono::steady_clock::time_point t) {
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
    };
    auto start = std::chrono::steady_clock::now();
    while (since(start) < 30.0 && !(poses.have_pose && images.flowing())) sleep_s(0.01);
    double flowing_after = since(start);
    // The target goes out once the probe's pose flows and the follower's reader is matched.
    auto t0 = std::chrono::steady_clock::now();
    bool sent = false;
    while (since(t0) < seconds) {
        if (!sent && poses.have_pose) {
            PublicationMatchedStatus st;
            wt->get_publication_matched_status(st);
            if (st.current_count > 0) {
                int64_t t = now_ns();
                poses.target.header().stamp().sec(int32_t(t / 1000000000LL));
                poses.target.header().stamp().nanosec(uint32_t(t % 1000000000LL));
                wt->write(&poses.target);
                sent = true;
            }
        }
        sleep_s(0.01);
    }
    emit("{\"event\":\"summary\"," + images.summary() + "," + poses.summary() +
         ",\"target_sent\":" + (sent ? "true" : "false") + ",\"flowing_after_s\":" +
         std::to_string(flowing_after) + "}");
    // Then wait for the node to go (the test stops it), at most 60 s.
    for (int i = 0; i < 6000 && (images.gone_ns == 0 || poses.gone_ns == 0); ++i) sleep_s(0.01);
    sleep_s(0.2);
    emit("{\"event\":\"done\"}");
    return 0;
}

static int talk(Peer& peer, const std::string& topic, uint32_t w, uint32_t h, double rate, double seconds,
                int readers) {
    Topic* t = peer.topic(topic, TypeSupport(new sensor_msgs::msg::dds_::Image_PubSubType()));
    DataWriter* wr = peer.publisher->create_datawriter(t, writer_qos(false, 5));
    if (!wr) Peer::fail("cannot create the writer");
    // Start once the readers matched (at most 20 s), so every frame has somewhere to go.
    for (int i = 0; i < 2000; ++i) {
        PublicationMatchedStatus st;
        wr->get_publication_matched_status(st);
        if (st.current_count >= readers) break;
        sleep_s(0.01);
    }
    sleep_s(0.5);
    Image m;
    m.height(h);
    m.width(w);
    m.encoding("mono8");
    m.is_bigendian(0);
    m.step(w);
    m.data().resize(size_t(w) * h);
    uint32_t frames = uint32_t(rate * seconds);
    auto t0 = std::chrono::steady_clock::now();
    for (uint32_t seq = 0; seq < frames; ++seq) {
        std::this_thread::sleep_until(t0 + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                               std::chrono::duration<double>(seq / rate)));
        auto& d = m.data();
        for (uint32_t i = 0; i < d.size(); ++i) d[i] = pixel(i, seq);
        m.header().frame_id("probe_" + std::to_string(seq));
        int64_t now = now_ns();
        m.header().stamp().sec(int32_t(now / 1000000000LL));
        m.header().stamp().nanosec(uint32_t(now % 1000000000LL));
        wr->write(&m);
    }
    sleep_s(0.5);
    emit("{\"event\":\"sent\",\"frames\":" + std::to_string(frames) + "}");
    return 0;
}

static int listen(Peer& peer, const std::string& topic, double seconds) {
    Topic* t = peer.topic(topic, TypeSupport(new sensor_msgs::msg::dds_::Image_PubSubType()));
    ImageCheck images;
    images.name = topic;
    images.want_encoding = "mono8";
    images.verify_pixels = true;
    DataReader* r = peer.subscriber->create_datareader(t, reader_qos(false, 5), &images);
    if (!r) Peer::fail("cannot create the reader");
    emit("{\"event\":\"ready\"}");
    sleep_s(seconds);
    emit("{\"event\":\"summary\"," + images.summary() + "}");
    return 0;
}

// A ROS 2 service client as rmw_fastrtps' is: request on rq<name>Request carrying
// related_sample_identity = (its reply reader, SN unknown); the reply on rr<name>Reply is the
// one whose related_sample_identity is (that reader, the request's sequence number).
template <class Req, class ReqType, class Resp, class RespType>
class ServiceClient : public DataReaderListener {
public:
    ServiceClient(Peer& peer, const std::string& service) {
        Topic* rq = peer.topic(service + "Request", TypeSupport(new ReqType()), "rq");
        Topic* rr = peer.topic(service + "Reply", TypeSupport(new RespType()), "rr");
        reader = peer.subscriber->create_datareader(rr, reader_qos(true, 10), this);
        writer = peer.publisher->create_datawriter(rq, writer_qos(true, 10));
        if (!reader || !writer) Peer::fail("cannot create the endpoints of " + service);
    }

    // As rclcpp's wait_for_service: both sides of the service matched (at most 20 s).
    bool wait_for_service() {
        for (int i = 0; i < 2000; ++i) {
            PublicationMatchedStatus p;
            SubscriptionMatchedStatus s;
            writer->get_publication_matched_status(p);
            reader->get_subscription_matched_status(s);
            if (p.current_count > 0 && s.current_count > 0) return true;
            sleep_s(0.01);
        }
        return false;
    }

    // Sends `req` and waits at most `seconds` for its reply.
    bool call(Req& req, Resp& out, double seconds) {
        rtps::WriteParams wp;
        wp.related_sample_identity().writer_guid(reader->guid());
        {
            std::lock_guard<std::mutex> g(mu);
            got = false;
            if (!writer->write(&req, wp)) return false;
            want = rtps::SampleIdentity();
            want.writer_guid(reader->guid());
            want.sequence_number(wp.sample_identity().sequence_number());
        }
        for (int i = 0; i < int(seconds * 100) && !got; ++i) sleep_s(0.01);
        std::lock_guard<std::mutex> g(mu);
        if (got) out = reply;
        return got;
    }

    void on_data_available(DataReader* r) override {
        Resp m;
        SampleInfo info;
        while (r->take_next_sample(&m, &info) == ReturnCode_t::RETCODE_OK) {
            std::lock_guard<std::mutex> g(mu);
            if (!info.valid_data) continue;
            if (info.related_sample_identity.writer_guid() == want.writer_guid() &&
                info.related_sample_identity.sequence_number() == want.sequence_number()) {
                reply = m;
                got = true;
            } else {
                ++foreign;
            }
        }
    }

    int foreign = 0;

private:
    DataReader* reader = nullptr;
    DataWriter* writer = nullptr;
    std::mutex mu;
    rtps::SampleIdentity want;
    std::atomic<bool> got{false};
    Resp reply;
};

using ParamReq = rcl_interfaces::srv::dds_::GetParameters_Request_;
using ParamResp = rcl_interfaces::srv::dds_::GetParameters_Response_;

static std::string value_json(const rcl_interfaces::msg::dds_::ParameterValue_& v) {
    std::ostringstream o;
    o.precision(17);
    o << "{\"type\":" << int(v.type()) << ",\"bool\":" << (v.bool_value() ? "true" : "false")
      << ",\"integer\":" << v.integer_value() << ",\"double\":" << v.double_value()
      << ",\"string\":" << jstr(v.string_value()) << ",\"double_array\":[";
    for (size_t i = 0; i < v.double_array_value().size(); ++i) o << (i ? "," : "") << v.double_array_value()[i];
    o << "]}";
    return o.str();
}

static int get_params(Peer& peer, const std::string& node, const std::vector<std::string>& names) {
    ServiceClient<ParamReq, rcl_interfaces::srv::dds_::GetParameters_Request_PubSubType, ParamResp,
                  rcl_interfaces::srv::dds_::GetParameters_Response_PubSubType>
        client(peer, node + "/get_parameters");
    if (!client.wait_for_service()) Peer::fail("no GetParameters service at " + node);
    ParamReq req;
    req.names(names);
    ParamResp reply;
    if (!client.call(req, reply, 10.0)) {
        emit("{\"event\":\"params\",\"answered\":false,\"foreign\":" + std::to_string(client.foreign) + "}");
        return 0;
    }
    std::string vals = "[";
    for (size_t i = 0; i < reply.values().size(); ++i) vals += (i ? "," : "") + value_json(reply.values()[i]);
    emit("{\"event\":\"params\",\"answered\":true,\"values\":" + vals + "]}");
    return 0;
}

namespace av = sononav_msgs::action::dds_;
using Uuid = unique_identifier_msgs::msg::dds_::UUID_;

// Feedback of one goal: how many, and the last step.
class FeedbackCount : public DataReaderListener {
public:
    Uuid goal;
    std::atomic<int> n{0};
    std::atomic<uint32_t> last_step{0};
    void on_data_available(DataReader* r) override {
        av::AcquireView_FeedbackMessage_ m;
        SampleInfo info;
        while (r->take_next_sample(&m, &info) == ReturnCode_t::RETCODE_OK) {
            if (!info.valid_data || m.goal_id().uuid() != goal.uuid()) continue;
            last_step = m.feedback().step();
            ++n;
        }
    }
};

// One goal of ACTION (e.g. /scan/acquire_view) as `ros2 action send_goal` drives it: send_goal,
// feedback, then get_result (`complete`), or cancel_goal after the first feedback, then
// get_result (`cancel`).
static int action(Peer& peer, const std::string& name, int view, uint32_t max_steps, const std::string& mode) {
    const std::string a = name + "/_action/";
    ServiceClient<av::AcquireView_SendGoal_Request_, av::AcquireView_SendGoal_Request_PubSubType,
                  av::AcquireView_SendGoal_Response_, av::AcquireView_SendGoal_Response_PubSubType>
        send_goal(peer, a + "send_goal");
    ServiceClient<av::AcquireView_GetResult_Request_, av::AcquireView_GetResult_Request_PubSubType,
                  av::AcquireView_GetResult_Response_, av::AcquireView_GetResult_Response_PubSubType>
        get_result(peer, a + "get_result");
    ServiceClient<action_msgs::srv::dds_::CancelGoal_Request_, action_msgs::srv::dds_::CancelGoal_Request_PubSubType,
                  action_msgs::srv::dds_::CancelGoal_Response_, action_msgs::srv::dds_::CancelGoal_Response_PubSubType>
        cancel_goal(peer, a + "cancel_goal");
    FeedbackCount feedback;
    Topic* ft = peer.topic(a + "feedback", TypeSupport(new av::AcquireView_FeedbackMessage_PubSubType()));
    if (!peer.subscriber->create_datareader(ft, reader_qos(true, 10), &feedback)) Peer::fail("no feedback reader");
    if (!send_goal.wait_for_service() || !get_result.wait_for_service() || !cancel_goal.wait_for_service())
        Peer::fail("no action server at " + name);

    std::array<uint8_t, 16> id;
    uint64_t seed = uint64_t(now_ns()) ^ (uint64_t(getpid()) << 32);
    for (auto& b : id) {
        seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
        b = uint8_t(seed >> 56);
    }
    feedback.goal.uuid(id);
    av::AcquireView_SendGoal_Request_ goal;
    goal.goal_id().uuid(id);
    goal.goal().view(uint8_t(view));
    goal.goal().max_steps(max_steps);
    av::AcquireView_SendGoal_Response_ accepted;
    if (!send_goal.call(goal, accepted, 20.0)) Peer::fail("send_goal unanswered");
    std::ostringstream o;
    o << "{\"event\":\"action\",\"accepted\":" << (accepted.accepted() ? "true" : "false");
    if (accepted.accepted()) {
        if (mode == "cancel") {
            for (int i = 0; i < 3000 && feedback.n == 0; ++i) sleep_s(0.01);
            action_msgs::srv::dds_::CancelGoal_Request_ c;
            c.goal_info().goal_id().uuid(id);
            action_msgs::srv::dds_::CancelGoal_Response_ cr;
            if (!cancel_goal.call(c, cr, 20.0)) Peer::fail("cancel_goal unanswered");
            o << ",\"cancel_return_code\":" << int(cr.return_code()) << ",\"canceling\":" << cr.goals_canceling().size();
        }
        av::AcquireView_GetResult_Request_ rq;
        rq.goal_id().uuid(id);
        av::AcquireView_GetResult_Response_ result;
        if (!get_result.call(rq, result, 120.0)) Peer::fail("get_result unanswered");
        o << ",\"status\":" << int(result.status()) << ",\"outcome\":" << int(result.result().outcome())
          << ",\"steps\":" << result.result().steps() << ",\"message\":" << jstr(result.result().message())
          << ",\"final_frame\":" << jstr(result.result().final_pose().header().frame_id());
    }
    sleep_s(0.2);
    o << ",\"feedback\":" << feedback.n << ",\"last_feedback_step\":" << feedback.last_step << "}";
    emit(o.str());
    return 0;
}

int main(int argc, char** argv) {
    if (argc < 3) {
        std::fprintf(stderr, "usage: fastdds_peer DOMAIN watch|talk|listen ...\n");
        return 2;
    }
    int domain = std::atoi(argv[1]);
    std::string cmd = argv[2];
    Peer peer(domain);
    if (cmd == "watch" && argc == 11) {
        double target[7];
        for (int i = 0; i < 7; ++i) target[i] = std::atof(argv[4 + i]);
        return watch(peer, std::atof(argv[3]), target);
    }
    if (cmd == "talk" && argc == 9)
        return talk(peer, argv[3], uint32_t(std::atoi(argv[4])), uint32_t(std::atoi(argv[5])), std::atof(argv[6]),
                    std::atof(argv[7]), std::atoi(argv[8]));
    if (cmd == "listen" && argc == 5) return listen(peer, argv[3], std::atof(argv[4]));
    if (cmd == "action" && argc == 7)
        return action(peer, argv[3], std::atoi(argv[4]), uint32_t(std::atoi(argv[5])), argv[6]);
    if (cmd == "params" && argc >= 5) return get_params(peer, argv[3], std::vector<std::string>(argv + 4, argv + argc));
    std::fprintf(stderr, "fastdds_peer: bad arguments for %s\n", cmd.c_str());
    return 2;
}
