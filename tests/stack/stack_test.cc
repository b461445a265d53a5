// The design card's third-party stack builds, links and works on this machine: FLANN answers
// k-nearest queries like a brute-force scan, HDF5 round-trips a checksummed dataset in the latest
// file format, and gRPC and protobuf link (a channel object is created; no traffic is sent).
#include <google/protobuf/stubs/common.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <hdf5.h>

#include <cstdio>
#include <filesystem>
#include <flann/flann.hpp>
#include <random>
#include <vector>

namespace {

TEST(StackTest, FlannKdTreeMatchesBruteForce) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-1, 1);
  const int n = 2000, d = 8, k = 5;
  std::vector<float> data(n * d), query(d);
  for (float& x : data) x = u(rng);
  for (float& x : query) x = u(rng);
  flann::Matrix<float> dataset(data.data(), n, d);
  flann::Index<flann::L2<float>> index(dataset, flann::KDTreeSingleIndexParams(10));
  index.buildIndex();
  std::vector<size_t> idx(k);
  std::vector<float> dist(k);
  flann::Matrix<size_t> indices(idx.data(), 1, k);
  flann::Matrix<float> dists(dist.data(), 1, k);
  index.knnSearch(flann::Matrix<float>(query.data(), 1, d), indices, dists, k,
                  flann::SearchParams(-1));
  std::vector<std::pair<float, size_t>> brute;
  for (int i = 0; i < n; ++i) {
    float s = 0;
    for (int j = 0; j < d; ++j) s += (data[i * d + j] - query[j]) * (data[i * d + j] - query[j]);
    brute.push_back({s, static_cast<size_t>(i)});
  }
  std::sort(brute.begin(), brute.end());
  for (int i = 0; i < k; ++i) EXPECT_EQ(idx[i], brute[i].second);
}

TEST(StackTest, Hdf5LatestFormatChecksummedRoundTrip) {
  const std::string path =
      (std::filesystem::temp_directory_path() / "fingersynth_stack_test.h5").string();
  const hid_t fapl = H5Pcreate(H5P_FILE_ACCESS);
  ASSERT_GE(H5Pset_libver_bounds(fapl, H5F_LIBVER_LATEST, H5F_LIBVER_LATEST), 0);
  const hid_t file = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl);
  ASSERT_GE(file, 0);
  const hsize_t dims[1] = {1000}, chunk[1] = {100};
  const hid_t space = H5Screate_simple(1, dims, nullptr);
  const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
  H5Pset_chunk(dcpl, 1, chunk);
  H5Pset_fletcher32(dcpl);
  std::vector<double> values(1000), back(1000);
  for (int i = 0; i < 1000; ++i) values[i] = 0.001 * i * i;
  const hid_t ds =
      H5Dcreate2(file, "values", H5T_IEEE_F64LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  ASSERT_GE(H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()), 0);
  H5Dclose(ds);
  H5Pclose(dcpl);
  H5Sclose(space);
  H5Fclose(file);
  const hid_t rf = H5Fopen(path.c_str(), H5F_ACC_RDONLY, fapl);
  ASSERT_GE(rf, 0);
  const hid_t rd = H5Dopen2(rf, "values", H5P_DEFAULT);
  ASSERT_GE(H5Dread(rd, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, back.data()), 0);
  H5Dclose(rd);
  H5Fclose(rf);
  H5Pclose(fapl);
  std::filesystem::remove(path);
  EXPECT_EQ(values, back);
}

TEST(StackTest, GrpcAndProtobufLink) {
  GOOGLE_PROTOBUF_VERIFY_VERSION;
  auto channel = grpc::CreateChannel("127.0.0.1:1", grpc::InsecureChannelCredentials());
  ASSERT_NE(channel, nullptr);
  EXPECT_EQ(channel->GetState(/*try_to_connect=*/false), GRPC_CHANNEL_IDLE);
  EXPECT_FALSE(grpc::Version().empty());
}

}  // namespace
