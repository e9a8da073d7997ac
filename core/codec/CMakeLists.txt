# dem_codec: in-memory encodings of states (native binary, LAMMPS data and dump text).
# No file I/O here either: callers read and write the bytes.
add_library(dem_codec src/codec.cc)
target_include_directories(dem_codec PUBLIC include)
target_link_libraries(dem_codec PUBLIC dem_core)
# codec.h includes dem/protocols.h for the checkpoint types (plain structs); link the library when it exists.
if(TARGET dem_protocols)
  target_link_libraries(dem_codec PUBLIC dem_protocols)
endif()
target_compile_options(dem_codec PRIVATE -O2)
