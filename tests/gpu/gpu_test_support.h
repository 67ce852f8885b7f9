#pragma once
// Every GPU test runs with the validation layer on, through the debug-utils messenger; any
// message fails the test (checked in TearDown, with the messages printed).
#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "vk/context.h"

namespace sgb::test {

inline vk::ContextOptions validated_options(bool synchronization = false) {
  vk::ContextOptions o;
  o.validation = true;
  o.synchronization_validation = synchronization;
  return o;
}

inline std::string describe_messages(const vk::Context& c) {
  std::string s;
  for (const vk::ValidationMessage& m : c.validation_messages()) s += "  [" + m.id_name + "] " + m.text + "\n";
  return s;
}

class GpuTest : public ::testing::Test {
 protected:
  virtual bool synchronization_validation() const { return false; }
  void SetUp() override { context = std::make_unique<vk::Context>(validated_options(synchronization_validation())); }
  void TearDown() override {
    ASSERT_TRUE(context->validation_enabled());
    EXPECT_EQ(context->validation_message_count(), 0u) << "validation messages:\n" << describe_messages(*context);
  }
  std::unique_ptr<vk::Context> context;
};

inline std::string scene_file(const std::string& name) { return std::string(SGB_SCENES_DIR) + "/" + name; }

}  // namespace sgb::test
