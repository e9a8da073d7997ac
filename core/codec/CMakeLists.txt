# dem_codec: in-memory encodings of states (native binary, LAMMPS data and dump text).
# No file I/O here either: callers read and write the bytes.
add_library(dem_codec
  src/native.cc
  src/lammps_frame.cc
  src/lammps_data.cc
  src/lammps_dump.cc
)
target_include_directories(dem_codec PUBLIC include)
# codec.h includes dem/protocols.h for the checkpoint types (plain structs).
target_link_libraries(dem_codec PUBLIC dem_protocols dem_core)
target_compile_options(dem_codec PRIVATE -O2)
