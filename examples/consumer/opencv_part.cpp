// The OpenCV component from an installed c2f: back-project a flat depth image.
#include <c2f/opencv/rgbd.hpp>

bool opencv_part_works() {
  c2f::opencv::RgbdFrame f;
  f.intrinsics = {4, 4, 2.0, 2.0, 1.5, 1.5};
  f.depth = cv::Mat(4, 4, CV_16UC1, cv::Scalar(1000));
  const cv::Mat xyz = c2f::opencv::frame_points(f);
  return xyz.at<cv::Vec3f>(2, 2)[2] == 1.0f;
}
