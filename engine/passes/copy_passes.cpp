#include "passes/copy_passes.h"

#include <algorithm>

#include "graph/graph_executor.h"

namespace sgb::passes {

using namespace graph;

BufferHandle add_upload_pass(Graph& g, const std::string& name, BufferHandle staging, BufferHandle target) {
  BufferHandle out;
  g.add_pass(name, [&](PassBuilder& b) {
    BufferHandle src = b.read(staging, Access::TransferRead);
    out = b.write(target, Access::TransferWrite);
    return [=, dst = out](PassContext& ctx) {
      VkBufferCopy region{0, 0, std::min(ctx.buffer_size(src), ctx.buffer_size(dst))};
      vkCmdCopyBuffer(ctx.cmd(), ctx.buffer(src), ctx.buffer(dst), 1, &region);
    };
  });
  return out;
}

BufferHandle add_upload_pass(Graph& g, const std::string& name, BufferHandle staging, const std::string& target_name) {
  const uint64_t bytes = g.resources().at(staging.index).buffer.size_bytes;
  BufferHandle out;
  g.add_pass(name, [&](PassBuilder& b) {
    BufferHandle src = b.read(staging, Access::TransferRead);
    out = b.write(b.create(target_name, BufferDesc{bytes, false}), Access::TransferWrite);
    return [=, dst = out](PassContext& ctx) {
      VkBufferCopy region{0, 0, bytes};
      vkCmdCopyBuffer(ctx.cmd(), ctx.buffer(src), ctx.buffer(dst), 1, &region);
    };
  });
  return out;
}

BufferHandle add_image_readback_pass(Graph& g, const std::string& name, ImageHandle image) {
  const ImageDesc desc = g.resources().at(image.index).image;
  const uint64_t bytes = uint64_t(desc.width) * desc.height * bytes_per_texel(desc.format);
  BufferHandle out;
  g.add_pass(name, [&](PassBuilder& b) {
    ImageHandle src = b.read(image, Access::TransferRead);
    out = b.write(b.create(name + "-buffer", BufferDesc{bytes, true}), Access::TransferWrite);
    return [=, dst = out](PassContext& ctx) {
      VkBufferImageCopy region{};
      region.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
      region.imageExtent = {desc.width, desc.height, 1};
      vkCmdCopyImageToBuffer(ctx.cmd(), ctx.image(src), VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, ctx.buffer(dst), 1, &region);
    };
  });
  g.export_resource(out, Access::HostRead);
  return out;
}

BufferHandle add_buffer_readback_pass(Graph& g, const std::string& name, BufferHandle buffer, uint64_t first_bytes) {
  const uint64_t size = g.resources().at(buffer.index).buffer.size_bytes;
  const uint64_t bytes = first_bytes == 0 ? size : std::min(first_bytes, size);
  BufferHandle out;
  g.add_pass(name, [&](PassBuilder& b) {
    BufferHandle src = b.read(buffer, Access::TransferRead);
    out = b.write(b.create(name + "-buffer", BufferDesc{bytes, true}), Access::TransferWrite);
    return [=, dst = out](PassContext& ctx) {
      VkBufferCopy region{0, 0, bytes};
      vkCmdCopyBuffer(ctx.cmd(), ctx.buffer(src), ctx.buffer(dst), 1, &region);
    };
  });
  g.export_resource(out, Access::HostRead);
  return out;
}

}  // namespace sgb::passes
