// A Fast DDS participant standing in for a LiDAR driver and realsense-ros on rmw_fastrtps:
// /scan at 10 Hz (best effort, SensorDataQoS as ydlidar_ros2_driver), 848x480 16UC1 depth at
// 30 fps and its CameraInfo (realsense-ros: SYSTEM_DEFAULT images, i.e. Fast DDS' writer
// defaults: reliable, transient local, keep last 1; DEFAULT camera_info), ROS 2 topic and type
// names. Usage: publisher DOMAIN SECONDS [MATCH_WAIT_S]  (prints "matched" lines and
// "done SCANS FRAMES").
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <thread>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include "sentinel_rosPubSubTypes.h"

using namespace eprosima::fastdds::dds;
namespace sm = sensor_msgs::msg::dds_;

struct Listener : public DataWriterListener {
  const char* name;
  explicit Listener(const char* n) : name(n) {}
  void on_publication_matched(DataWriter*, const PublicationMatchedStatus& s) override {
    std::printf("matched %s %d\n", name, s.current_count);
    std::fflush(stdout);
  }
};

static void stamp(std_msgs::msg::dds_::Header_& h, const char* frame) {
  auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
      std::chrono::system_clock::now().time_since_epoch()).count();
  h.stamp_().sec_(static_cast<int32_t>(ns / 1000000000));
  h.stamp_().nanosec_(static_cast<uint32_t>(ns % 1000000000));
  h.frame_id_(frame);
}

int main(int argc, char** argv) {
  if (argc < 3) return 2;
  int domain = std::atoi(argv[1]);
  double seconds = std::atof(argv[2]);
  double match_wait_s = argc > 3 ? std::atof(argv[3]) : 20.0;
  // PARTICIPANT_QOS_DEFAULT: the default profile of FASTRTPS_DEFAULT_PROFILES_FILE, if set,
  // exactly as rmw_fastrtps builds a ROS node's participant.
  DomainParticipant* p = DomainParticipantFactory::get_instance()->create_participant(
      domain, PARTICIPANT_QOS_DEFAULT);
  if (!p) { std::printf("no participant\n"); return 1; }
  TypeSupport t_scan(new sm::LaserScan_PubSubType());
  TypeSupport t_img(new sm::Image_PubSubType());
  TypeSupport t_info(new sm::CameraInfo_PubSubType());
  t_scan.register_type(p);
  t_img.register_type(p);
  t_info.register_type(p);
  Topic* scan_topic = p->create_topic("rt/scan", t_scan.get_type_name(), TOPIC_QOS_DEFAULT);
  Topic* img_topic = p->create_topic("rt/camera/depth/image_rect_raw", t_img.get_type_name(),
                                     TOPIC_QOS_DEFAULT);
  Topic* info_topic = p->create_topic("rt/camera/depth/camera_info", t_info.get_type_name(),
                                      TOPIC_QOS_DEFAULT);
  Publisher* pub = p->create_publisher(PUBLISHER_QOS_DEFAULT);

  DataWriterQos q_scan = DATAWRITER_QOS_DEFAULT;  // SensorDataQoS
  q_scan.reliability().kind = BEST_EFFORT_RELIABILITY_QOS;
  q_scan.durability().kind = VOLATILE_DURABILITY_QOS;
  q_scan.history().kind = KEEP_LAST_HISTORY_QOS;
  q_scan.history().depth = 5;
  DataWriterQos q_img = DATAWRITER_QOS_DEFAULT;  // SYSTEM_DEFAULT: Fast DDS' own defaults
  q_img.publish_mode().kind = ASYNCHRONOUS_PUBLISH_MODE;  // rmw_fastrtps' default mode
  DataWriterQos q_info = DATAWRITER_QOS_DEFAULT;  // rclcpp default: reliable, volatile, 10
  q_info.reliability().kind = RELIABLE_RELIABILITY_QOS;
  q_info.durability().kind = VOLATILE_DURABILITY_QOS;
  q_info.history().kind = KEEP_LAST_HISTORY_QOS;
  q_info.history().depth = 10;
  q_info.publish_mode().kind = ASYNCHRONOUS_PUBLISH_MODE;
  Listener l_scan("scan"), l_img("depth"), l_info("camera_info");
  DataWriter* w_scan = pub->create_datawriter(scan_topic, q_scan, &l_scan);
  DataWriter* w_img = pub->create_datawriter(img_topic, q_img, &l_img);
  DataWriter* w_info = pub->create_datawriter(info_topic, q_info, &l_info);
  if (!w_scan || !w_img || !w_info) { std::printf("no writer\n"); return 1; }

  const int beams = 720, w = 848, h = 480;
  sm::LaserScan_ scan;
  scan.angle_min_(static_cast<float>(-M_PI));
  scan.angle_increment_(static_cast<float>(2 * M_PI / beams));
  scan.angle_max_(static_cast<float>(-M_PI + (beams - 1) * 2 * M_PI / beams));
  scan.scan_time_(0.1f);
  scan.range_min_(0.15f);
  scan.range_max_(12.0f);
  scan.ranges_(std::vector<float>(beams, 3.0f));
  sm::Image_ img;
  img.height_(h); img.width_(w); img.encoding_("16UC1"); img.is_bigendian_(0); img.step_(2 * w);
  std::vector<uint8_t> data(static_cast<size_t>(2) * w * h);
  const double fx = w / 2.0 / std::tan(87.0 / 2 * M_PI / 180), cx = (w - 1) / 2.0;
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      double x = (u - cx) / fx;
      uint16_t mm = static_cast<uint16_t>(std::lround(3000.0 / std::sqrt(1 + x * x)));
      data[2 * (v * w + u)] = mm & 0xff;
      data[2 * (v * w + u) + 1] = mm >> 8;
    }
  img.data_(data);
  sm::CameraInfo_ info;
  info.height_(h); info.width_(w); info.distortion_model_("plumb_bob");
  const double fy = h / 2.0 / std::tan(58.0 / 2 * M_PI / 180), cy = (h - 1) / 2.0;
  info.k_({fx, 0, cx, 0, fy, cy, 0, 0, 1});
  info.r_({1, 0, 0, 0, 1, 0, 0, 0, 1});
  info.p_({fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0});
  info.d_(std::vector<double>(5, 0.0));

  // Wait for the node (up to MATCH_WAIT_S), then publish on a 30 Hz clock: depth every tick, a scan
  // every third.
  for (int i = 0; i < static_cast<int>(match_wait_s * 10); ++i) {
    PublicationMatchedStatus s1, s2;
    w_scan->get_publication_matched_status(s1);
    w_img->get_publication_matched_status(s2);
    if (s1.current_count > 0 && s2.current_count > 0) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  auto t0 = std::chrono::steady_clock::now();
  long ticks = std::lround(seconds * 30), scans = 0, frames = 0;
  for (long k = 0; k < ticks; ++k) {
    std::this_thread::sleep_until(t0 + std::chrono::microseconds(k * 33333));
    if (k % 3 == 0) {
      stamp(scan.header_(), "laser");
      w_scan->write(&scan);
      ++scans;
    }
    stamp(img.header_(), "camera_depth_optical_frame");
    info.header_(img.header_());
    w_img->write(&img);
    w_info->write(&info);
    ++frames;
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  std::printf("done %ld %ld\n", scans, frames);
  std::fflush(stdout);
  p->delete_contained_entities();
  DomainParticipantFactory::get_instance()->delete_participant(p);
  return 0;
}
