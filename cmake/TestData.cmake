# Unpacks the test recordings shipped in tests/data/ into the build folder at configure time
# (tests/data/README.md). CMake's own archive code reads .tar.xz, so no xz or tar program is needed.
#
#   strapcal_unpack_test_data(ARCHIVE SUMS DESTINATION)
#
# ARCHIVE: a .tar.xz; SUMS: a sha256sum-format list of the files it holds; DESTINATION: the folder
# that receives them. Files already there with the right sha256 are left alone; otherwise the
# archive is extracted again and every listed file checked. A mismatch stops the configuration.
function(strapcal_unpack_test_data archive sums destination)
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${archive} ${sums})
  file(STRINGS ${sums} lines REGEX "^[0-9a-f]+  .+$")
  if(NOT lines)
    message(FATAL_ERROR "strapcal: ${sums} lists no files; expected lines '<sha256>  <file name>'")
  endif()
  set(names "")
  set(hashes "")
  foreach(line IN LISTS lines)
    string(REGEX REPLACE "^([0-9a-f]+)  (.+)$" "\\1" hash "${line}")
    string(REGEX REPLACE "^([0-9a-f]+)  (.+)$" "\\2" name "${line}")
    list(APPEND names "${name}")
    list(APPEND hashes "${hash}")
  endforeach()

  # Up to date?
  set(fresh TRUE)
  foreach(name hash IN ZIP_LISTS names hashes)
    if(NOT EXISTS ${destination}/${name})
      set(fresh FALSE)
      break()
    endif()
    file(SHA256 ${destination}/${name} have)
    if(NOT have STREQUAL hash)
      set(fresh FALSE)
      break()
    endif()
  endforeach()
  if(fresh)
    return()
  endif()

  if(NOT EXISTS ${archive})
    message(FATAL_ERROR "strapcal: test data ${archive} is missing; it is part of the repository "
            "(git checkout -- tests/data)")
  endif()
  message(STATUS "strapcal: unpacking ${archive} into ${destination}")
  file(REMOVE_RECURSE ${destination})
  file(ARCHIVE_EXTRACT INPUT ${archive} DESTINATION ${destination} TOUCH)
  foreach(name hash IN ZIP_LISTS names hashes)
    if(NOT EXISTS ${destination}/${name})
      message(FATAL_ERROR "strapcal: ${archive} does not hold ${name} (listed in ${sums})")
    endif()
    file(SHA256 ${destination}/${name} have)
    if(NOT have STREQUAL hash)
      file(REMOVE_RECURSE ${destination})
      message(FATAL_ERROR "strapcal: ${name} from ${archive} has sha256 ${have}; ${sums} expects ${hash}. "
              "The archive is damaged or was changed without updating ${sums}.")
    endif()
  endforeach()
endfunction()
