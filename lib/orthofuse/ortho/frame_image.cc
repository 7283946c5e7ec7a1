#include "orthofuse/ortho/frame_image.h"

#include <sys/mman.h>

#include <cstdio>
#include <cstring>
#include <mutex>
#include <new>
#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "orthofuse/ortho/huge_pages.h"
#include "orthofuse/ortho/opencv_frames.h"
#include "orthofuse/util/error.h"

namespace orthofuse {
namespace ortho {

FrameImage FrameImage::Copy(int width, int height, int channels, const uint8_t* pixels, size_t stride_bytes) {
  auto buffer = std::make_shared<std::vector<uint8_t>>(static_cast<size_t>(width) * height * channels);
  const size_t row_bytes = static_cast<size_t>(width) * channels;
  for (int y = 0; y < height; ++y) {
    std::memcpy(buffer->data() + y * row_bytes, pixels + y * stride_bytes, row_bytes);
  }
  FrameImage f;
  f.width = width;
  f.height = height;
  f.channels = channels;
  f.stride_bytes = row_bytes;
  f.data = buffer->data();
  f.owner = buffer;
  return f;
}

namespace {

// Frame-sized pixel buffers, recycled: decoding 84 frames into fresh
// allocations costs ~1500 page faults each (expensive on virtual machines),
// so decoded frames go into pooled buffers (huge pages requested) that
// return to the pool when the last FrameImage using them is dropped; 2 MB
// aligned (huge_pages.h). The
// pool holds at most as many buffers as frames were alive at once.
class BufferPool : public std::enable_shared_from_this<BufferPool> {
 public:
  explicit BufferPool(size_t bytes) : bytes_(bytes) {}
  ~BufferPool() {
    for (void* p : free_) internal::UnmapHugePages(p, bytes_);
  }
  // A buffer whose ownership ends by returning it to the pool.
  std::shared_ptr<uint8_t> Acquire() {
    void* p = nullptr;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!free_.empty()) {
        p = free_.back();
        free_.pop_back();
      }
    }
    if (!p) p = internal::MapHugePages(bytes_);
    std::shared_ptr<BufferPool> self = shared_from_this();
    return std::shared_ptr<uint8_t>(static_cast<uint8_t*>(p), [self](uint8_t* q) { self->Release(q); });
  }

 private:
  void Release(void* p) {
    std::lock_guard<std::mutex> lock(mutex_);
    free_.push_back(p);
  }
  size_t bytes_;
  std::mutex mutex_;
  std::vector<void*> free_;
};

// The file's bytes into *bytes (resized to the file's size). The callers
// pass a per-thread buffer that is reused: a fresh ~400 KB vector per frame
// is zero-filled first-touch memory every time (freed memory of a thread's
// malloc arena goes back to the kernel), ~100 page faults per frame.
void ReadFileBytes(const std::string& path, std::vector<uint8_t>* bytes) {
  FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) throw InputError(path, 0, "cannot open the frame image");
  std::fseek(f, 0, SEEK_END);
  const long size = std::ftell(f);
  std::fseek(f, 0, SEEK_SET);
  bytes->clear();
  if (size > 0) {
    bytes->resize(static_cast<size_t>(size));
    if (std::fread(bytes->data(), 1, bytes->size(), f) != bytes->size()) bytes->clear();
  }
  std::fclose(f);
  if (bytes->empty()) throw InputError(path, 0, "cannot read the frame image");
}

// Lets cv::imdecode decode straight into a pooled buffer: a Mat with this
// allocator gets `buffer` from Mat::create when the image fits (once), and
// OpenCV's own allocation otherwise (an exception here makes Mat::create
// fall back to the default allocator). Decoding into an empty Mat with it,
// rather than into a header over the buffer, tells a failed decode apart:
// imdecode leaves its output untouched when the data has no known format or
// no readable header, so a header over the buffer would come back
// "decoded", holding the buffer's previous pixels.
class BufferMatAllocator : public cv::MatAllocator {
 public:
  BufferMatAllocator(uint8_t* buffer, size_t bytes) : buffer_(buffer), bytes_(bytes) {}
  cv::UMatData* allocate(int dims, const int* sizes, int type, void* data0, size_t* step, cv::AccessFlag,
                         cv::UMatUsageFlags) const override {
    if (data0 || used_) throw std::bad_alloc();
    size_t total = CV_ELEM_SIZE(type);
    for (int i = dims - 1; i >= 0; --i) {
      if (step) step[i] = total;
      total *= static_cast<size_t>(sizes[i]);
    }
    if (total > bytes_) throw std::bad_alloc();
    used_ = true;
    auto* u = new cv::UMatData(this);
    u->data = u->origdata = buffer_;
    u->size = total;
    u->flags |= cv::UMatData::USER_ALLOCATED;
    return u;
  }
  bool allocate(cv::UMatData* u, cv::AccessFlag, cv::UMatUsageFlags) const override { return u != nullptr; }
  void deallocate(cv::UMatData* u) const override { delete u; }  // the buffer belongs to the pool

 private:
  uint8_t* buffer_;
  size_t bytes_;
  mutable bool used_ = false;
};

}  // namespace

FrameSource FramesFromFlight(const CameraSensor& cam) {
  FrameSource source;
  source.num_frames = cam.frames.size();
  // The loaders own copies of the paths: the source may outlive `cam`.
  auto paths = std::make_shared<std::vector<std::string>>();
  for (size_t i = 0; i < cam.frames.size(); ++i) paths->push_back(cam.FramePath(i));
  const int width = cam.model.width, height = cam.model.height;
  auto pool = std::make_shared<BufferPool>(static_cast<size_t>(width) * height * 3);
  source.load = [paths, width, height, pool](size_t i) {
    const std::string& path = paths->at(i);
    thread_local std::vector<uint8_t> bytes;  // reused by this thread's next frame
    ReadFileBytes(path, &bytes);
    std::shared_ptr<uint8_t> buffer = pool->Acquire();
    BufferMatAllocator allocator(buffer.get(), static_cast<size_t>(width) * height * 3);
    cv::Mat m;  // declared after the allocator: released before it
    m.allocator = &allocator;
    cv::imdecode(bytes, cv::IMREAD_COLOR, &m);  // decodes into the buffer when the size matches
    if (m.empty()) throw InputError(path, 0, "cannot decode the frame image");
    if (m.cols != width || m.rows != height) {
      throw InputError(path, 0,
                       "frame is " + std::to_string(m.cols) + "x" + std::to_string(m.rows) +
                           ", the camera model says " + std::to_string(width) + "x" + std::to_string(height));
    }
    FrameImage f;
    f.width = width;
    f.height = height;
    f.channels = 3;
    f.stride_bytes = m.step[0];
    if (m.data == buffer.get()) {
      f.data = buffer.get();
      f.owner = buffer;
    } else {  // decoded elsewhere (e.g. rotated by its EXIF orientation): keep OpenCV's buffer
      m.allocator = nullptr;  // copies of the header must not name the allocator on this stack
      f = FrameImageFromMat(m);
    }
    return f;
  };
  source.load_reduced = [paths](size_t i) {
    const std::string& path = paths->at(i);
    cv::Mat m = cv::imread(path, cv::IMREAD_REDUCED_COLOR_8);
    if (m.empty()) throw InputError(path, 0, "cannot decode the frame image");
    return FrameImageFromMat(m);
  };
  if (!cam.mask_path.empty()) {
    cv::Mat mask = cv::imread(cam.mask_path, cv::IMREAD_GRAYSCALE);
    if (mask.empty()) throw InputError(cam.mask_path, 0, "cannot decode the camera mask image");
    if (mask.cols != width || mask.rows != height) {
      throw InputError(cam.mask_path, 0,
                       "mask is " + std::to_string(mask.cols) + "x" + std::to_string(mask.rows) +
                           ", the camera is " + std::to_string(width) + "x" + std::to_string(height));
    }
    source.mask = FrameImageFromMat(mask);
  }
  return source;
}

}  // namespace ortho
}  // namespace orthofuse
