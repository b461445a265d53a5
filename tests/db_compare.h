// Table-for-table comparison of two database contents (the tests of builds, merges and files).
#pragma once

#include <gtest/gtest.h>

#include <tuple>

#include "index/database.h"

namespace fingersynth::testing {

// Tables equal; with same_build also the manifest and build parameters (a merge of several
// manifests' databases has its own).
inline void ExpectSameTables(const DatabaseContents& a, const DatabaseContents& b,
                             bool same_build = true) {
  ASSERT_EQ(a.takes.size(), b.takes.size());
  for (size_t t = 0; t < a.takes.size(); ++t) {
    EXPECT_EQ(a.takes[t].name, b.takes[t].name);
    EXPECT_EQ(a.takes[t].source, b.takes[t].source);
    EXPECT_EQ(a.takes[t].frames, b.takes[t].frames);
    EXPECT_EQ(a.takes[t].frame_time, b.takes[t].frame_time);
  }
  if (same_build) {
    EXPECT_EQ(a.manifest_hash, b.manifest_hash);
    EXPECT_EQ(a.build_params_json, b.build_params_json);
  }
  EXPECT_EQ(a.hand_model_json, b.hand_model_json);
  ASSERT_EQ(a.num_segments(), b.num_segments());
  for (int i = 0; i < a.num_segments(); ++i) {
    const DbSegment &x = a.segments[i], &y = b.segments[i];
    EXPECT_EQ(std::tie(x.hand, x.take, x.frame_begin, x.frame_end, x.row_begin, x.kind, x.class_id,
                       x.variant_row, x.previous, x.next),
              std::tie(y.hand, y.take, y.frame_begin, y.frame_end, y.row_begin, y.kind, y.class_id,
                       y.variant_row, y.previous, y.next))
        << "segment " << i;
  }
  EXPECT_EQ(a.raw_features, b.raw_features);
  for (int h = 0; h < 2; ++h) {
    const DbHand &x = a.hands[h], &y = b.hands[h];
    EXPECT_EQ(x.present, y.present);
    EXPECT_EQ(x.joints, y.joints);
    EXPECT_EQ(x.rest_offsets, y.rest_offsets);
    EXPECT_EQ(x.frame_take, y.frame_take);
    EXPECT_EQ(x.frame_index, y.frame_index);
    EXPECT_EQ(x.frame_segment, y.frame_segment);
    EXPECT_EQ(x.rotations, y.rotations);
    EXPECT_EQ(x.wrist_position, y.wrist_position);
    EXPECT_EQ(x.wrist_rotation, y.wrist_rotation);
    EXPECT_EQ(x.tip_clearance, y.tip_clearance);
    EXPECT_EQ(x.contact_sensors, y.contact_sensors);
    EXPECT_EQ(x.num_variant_rows, y.num_variant_rows);
    ASSERT_EQ(x.variants.size(), y.variants.size());
    for (size_t k = 0; k < x.variants.size(); ++k) {
      EXPECT_EQ(x.variants[k].rotations, y.variants[k].rotations);
      EXPECT_EQ(x.variants[k].change, y.variants[k].change);
      EXPECT_EQ(x.variants[k].depth_before, y.variants[k].depth_before);
      EXPECT_EQ(x.variants[k].depth_after, y.variants[k].depth_after);
    }
  }
  ASSERT_EQ(a.partitions.size(), b.partitions.size());
  for (size_t p = 0; p < a.partitions.size(); ++p) {
    EXPECT_EQ(a.partitions[p].segments, b.partitions[p].segments);
    EXPECT_EQ(a.partitions[p].features, b.partitions[p].features);
    EXPECT_TRUE(a.partitions[p].knn_blob == b.partitions[p].knn_blob) << a.partitions[p].name();
  }
}

}  // namespace fingersynth::testing
