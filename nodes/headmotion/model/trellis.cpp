// Matching and decoding (see motion.hpp): the two-stage candidate search (Eq. 10-12), the trellis, offline Viterbi
// over a phrase and the streaming beam/Viterbi decoder with its partial traceback and forced commits (Eq. 13-15).
#include <algorithm>
#include <limits>
#include <numeric>

#include "headmotion/model/motion.hpp"

namespace moodflow::headmotion {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The candidate pool of stage 1: every segment of the top M database phrases.
std::vector<int> phrase_pool(const MotionDatabase& db, const Eigen::VectorXd& phrase_features, const MatchOptions& o) {
  std::vector<int> pool;
  for (int ph : db.top_phrases(phrase_features, o.phrases)) {
    const DbPhrase& q = db.phrases()[static_cast<std::size_t>(ph)];
    for (int s = q.first; s < q.last; ++s) pool.push_back(s);
  }
  return pool;
}

// Stage 2 over a pool: the top K by node cost.
Stage top_candidates(const MotionDatabase& db, const Segment& test, const std::vector<int>& pool,
                     const MatchOptions& o) {
  std::vector<std::pair<double, int>> c;
  for (int s : pool) c.emplace_back(db.node_cost(test, s, o), s);
  const int k = std::min<int>(o.candidates, static_cast<int>(c.size()));
  std::partial_sort(c.begin(), c.begin() + k, c.end());
  Stage st;
  for (int i = 0; i < k; ++i)
    st.db.push_back(c[static_cast<std::size_t>(i)].second), st.cost.push_back(c[static_cast<std::size_t>(i)].first);
  return st;
}

}  // namespace

std::vector<Stage> build_trellis(const MotionDatabase& db, const Segmentation& test, int phrase,
                                 const MatchOptions& o) {
  const Phrase& p = test.phrases[static_cast<std::size_t>(phrase)];
  const std::vector<int> pool = phrase_pool(db, p.features, o);
  std::vector<Stage> stages;
  for (int t = p.first_segment; t < p.last_segment; ++t)
    stages.push_back(top_candidates(db, test.segments[static_cast<std::size_t>(t)], pool, o));
  return stages;
}

Stage match_segment(const MotionDatabase& db, const Segment& test, const Eigen::VectorXd& phrase_features,
                    const MatchOptions& o) {
  return top_candidates(db, test, phrase_pool(db, phrase_features, o), o);
}

DecodedPath viterbi(const MotionDatabase& db, const std::vector<Stage>& stages, const MatchOptions& o) {
  DecodedPath out;
  if (stages.empty()) return out;
  std::vector<std::vector<double>> acc(stages.size());
  std::vector<std::vector<int>> back(stages.size());
  acc[0] = stages[0].cost;
  back[0].assign(stages[0].db.size(), -1);
  for (std::size_t t = 1; t < stages.size(); ++t) {
    acc[t].assign(stages[t].db.size(), kInf);
    back[t].assign(stages[t].db.size(), -1);
    for (std::size_t j = 0; j < stages[t].db.size(); ++j) {
      for (std::size_t i = 0; i < stages[t - 1].db.size(); ++i) {
        const double v = acc[t - 1][i] + db.transition_cost(stages[t - 1].db[i], stages[t].db[j], o);
        if (v < acc[t][j]) {
          acc[t][j] = v;
          back[t][j] = static_cast<int>(i);
        }
      }
      acc[t][j] += stages[t].cost[j];
    }
  }
  int best = static_cast<int>(std::min_element(acc.back().begin(), acc.back().end()) - acc.back().begin());
  out.cost = acc.back()[static_cast<std::size_t>(best)];
  out.db.resize(stages.size());
  for (std::size_t t = stages.size(); t-- > 0;) {
    out.db[t] = stages[t].db[static_cast<std::size_t>(best)];
    best = back[t][static_cast<std::size_t>(best)];
  }
  return out;
}

double path_cost(const MotionDatabase& db, const std::vector<Stage>& stages, const std::vector<int>& choice,
                 const MatchOptions& o) {
  double c = 0;
  for (std::size_t t = 0; t < stages.size(); ++t) {
    const auto it = std::find(stages[t].db.begin(), stages[t].db.end(), choice[t]);
    c += it == stages[t].db.end() ? kInf : stages[t].cost[static_cast<std::size_t>(it - stages[t].db.begin())];
    if (t > 0) c += db.transition_cost(choice[t - 1], choice[t], o);
  }
  return c;
}

int StreamingDecoder::best_state(const std::vector<State>& stage) {
  int best = 0;
  for (std::size_t j = 1; j < stage.size(); ++j) {
    if (stage[j].cost < stage[static_cast<std::size_t>(best)].cost) best = static_cast<int>(j);
  }
  return best;
}

StreamingDecoder::StreamingDecoder(const MotionDatabase& db, const MatchOptions& o, int beam, int max_lag)
    : db_(db), o_(o), beam_(std::max(1, beam)), lag_(std::max(0, max_lag)) {}

std::vector<int> StreamingDecoder::commit_upto(int stage_excl, int from_state) {
  // Trace back from state `from_state` of the newest stage; commit stages [first_, stage_excl).
  const int newest = first_ + static_cast<int>(stages_.size()) - 1;
  std::vector<int> idx(stages_.size());
  int s = from_state;
  for (int t = newest; t >= first_; --t) {
    idx[static_cast<std::size_t>(t - first_)] = s;
    s = stages_[static_cast<std::size_t>(t - first_)][static_cast<std::size_t>(s)].back;
  }
  std::vector<int> out;
  const int n = stage_excl - first_;
  for (int k = 0; k < n; ++k) {
    out.push_back(stages_[static_cast<std::size_t>(k)][static_cast<std::size_t>(idx[static_cast<std::size_t>(k)])].db);
    lags_.push_back(newest - (first_ + k));
  }
  // Keep only what descends from the committed choice: the new first stage's states whose back pointer is it.
  if (n > 0 && n < static_cast<int>(stages_.size())) {
    const int keep = idx[static_cast<std::size_t>(n - 1)];
    auto& nxt = stages_[static_cast<std::size_t>(n)];
    for (auto& st : nxt) {
      if (st.back != keep) st.cost = kInf;
    }
    for (auto& st : nxt) st.back = -1;
  }
  stages_.erase(stages_.begin(), stages_.begin() + n);
  first_ = stage_excl;
  // Propagate the pruning (infinite costs) forward.
  for (std::size_t t = 1; t < stages_.size(); ++t) {
    for (auto& st : stages_[t]) {
      if (st.back >= 0 && stages_[t - 1][static_cast<std::size_t>(st.back)].cost == kInf) st.cost = kInf;
    }
  }
  return out;
}

std::vector<int> StreamingDecoder::push(const Stage& s) {
  std::vector<State> cur;
  for (std::size_t j = 0; j < s.db.size(); ++j) {
    State st{kInf, s.db[j], -1};
    if (stages_.empty()) {
      st.cost = s.cost[j];
    } else {
      const auto& prev = stages_.back();
      for (std::size_t i = 0; i < prev.size(); ++i) {
        if (prev[i].cost == kInf) continue;
        const double v = prev[i].cost + db_.transition_cost(prev[i].db, s.db[j], o_) + s.cost[j];
        if (v < st.cost) {
          st.cost = v;
          st.back = static_cast<int>(i);
        }
      }
    }
    cur.push_back(st);
  }
  // Beam: keep the B best states.
  if (static_cast<int>(cur.size()) > beam_) {
    std::vector<double> costs;
    for (const auto& st : cur) costs.push_back(st.cost);
    std::nth_element(costs.begin(), costs.begin() + (beam_ - 1), costs.end());
    const double cut = costs[static_cast<std::size_t>(beam_ - 1)];
    int kept = 0;
    for (auto& st : cur) {
      if (st.cost > cut || (st.cost == cut && kept >= beam_)) {
        st.cost = kInf;
      } else {
        ++kept;
      }
    }
  }
  stages_.push_back(std::move(cur));
  // Partial traceback: the deepest stage where every surviving state's ancestry meets.
  const int newest = first_ + static_cast<int>(stages_.size()) - 1;
  std::vector<int> anc;
  for (std::size_t j = 0; j < stages_.back().size(); ++j) {
    if (stages_.back()[j].cost < kInf) anc.push_back(static_cast<int>(j));
  }
  int converged = -1;  // stage index (absolute) at which all ancestries are one state
  for (int t = newest; t >= first_ && !anc.empty(); --t) {
    std::sort(anc.begin(), anc.end());
    anc.erase(std::unique(anc.begin(), anc.end()), anc.end());
    if (anc.size() == 1) {
      converged = t;
      break;
    }
    if (t == first_) break;
    for (int& a : anc) a = stages_[static_cast<std::size_t>(t - first_)][static_cast<std::size_t>(a)].back;
  }
  int best = best_state(stages_.back());
  std::vector<int> out;
  if (converged >= first_ && converged < newest) {
    out = commit_upto(converged + 1, best);  // stages up to the meeting point are settled
  }
  if (newest - first_ >= lag_) {  // the oldest uncommitted stage is L stages old: force it
    ++forced_;
    // The best state again: commit_upto may have pruned the newest stage.
    best = best_state(stages_.back());
    auto more = commit_upto(newest - lag_ + 1, best);
    out.insert(out.end(), more.begin(), more.end());
  }
  return out;
}

std::vector<int> StreamingDecoder::finish() {
  if (stages_.empty()) return {};
  int best = best_state(stages_.back());
  return commit_upto(first_ + static_cast<int>(stages_.size()), best);
}

}  // namespace moodflow::headmotion
