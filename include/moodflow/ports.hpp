// Typed ports, declared as data. A node declares `static constexpr In<T> kName{"name", "doc"}` and
// `static constexpr Out<T> ...`; the graph validator checks every connection's types before any node
// opens. `AnyPacket` ports accept every type; an `Out<AnyPacket>` with `same_as` takes the type of the
// named input's upstream (a passthrough stays typed).
#pragma once

#include <string_view>

#include "moodflow/packet.hpp"

namespace moodflow {

// Marker type: a port that carries packets of any type.
struct AnyPacket {};
template <>
struct PacketTypeTraits<AnyPacket> {
  static constexpr std::string_view kName = "any";
};

enum class PortFlags : unsigned { kNone = 0, kOptional = 1 };

template <class T>
struct In {
  using type = T;
  std::string_view name;
  std::string_view doc;
  PortFlags flags = PortFlags::kNone;
  constexpr bool optional() const { return flags == PortFlags::kOptional; }
};

template <class T>
struct Out {
  using type = T;
  std::string_view name;
  std::string_view doc;
  std::string_view same_as = {};  // for Out<AnyPacket>: the input whose type this output forwards
};

}  // namespace moodflow
