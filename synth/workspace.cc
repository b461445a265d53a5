#include "synth/workspace.h"

namespace fingersynth::synth {

WorkspacePool::Handle::~Handle() {
  if (pool_ == nullptr || ws_ == nullptr) return;
  std::lock_guard<std::mutex> lock(pool_->mu_);
  pool_->idle_.push_back(std::move(ws_));
}

WorkspacePool::Handle WorkspacePool::Acquire() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (!idle_.empty()) {
      std::unique_ptr<Workspace> ws = std::move(idle_.back());
      idle_.pop_back();
      return Handle(this, std::move(ws));
    }
  }
  return Handle(this, std::make_unique<Workspace>());
}

size_t WorkspacePool::idle() const {
  std::lock_guard<std::mutex> lock(mu_);
  return idle_.size();
}

}  // namespace fingersynth::synth
