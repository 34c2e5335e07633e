# Fetches the ONNX Runtime C/C++ headers at configure time when no copy is found, so that
# `pip install .` needs neither root, nor a system package, nor scripts/fetch-ort-headers.sh first.
#
# The source is Debian's libonnxruntime-dev, the same as scripts/fetch-ort-headers.sh: first the .deb
# named below, downloaded over HTTPS with CMake's own client and checked against its SHA-256 (any
# distribution, no apt); if that file has left the archive (a newer trixie revision), apt-get on a
# Debian/Ubuntu machine fetches the current one with a throw-away sources list, signature-checked by
# apt. Only the headers are kept. The .deb is amd64's, but its headers are the same on every
# architecture: aarch64 builds use them too. Headers 1.21 (API 21) work with libraries >= 1.21.

set(GAITCAST_ORT_DEB_VERSION "1.21.0+dfsg-1")
set(GAITCAST_ORT_DEB_URL
  "https://deb.debian.org/debian/pool/main/o/onnxruntime/libonnxruntime-dev_1.21.0%2bdfsg-1_amd64.deb")
set(GAITCAST_ORT_DEB_SHA256 "14f7d959d5deacbcf1504830d4189f91fc67382b399ed9ae9d3aa9c4050ced08")

# Leaves the headers in DEST/include; LOG_VAR gets one line per failed attempt, for the error message.
function(gaitcast_fetch_ort_headers DEST LOG_VAR)
  set(_log "")
  set(_work "${DEST}-download")
  file(REMOVE_RECURSE "${_work}")
  message(STATUS "gaitcast: fetching the ONNX Runtime headers: Debian trixie libonnxruntime-dev "
                 "${GAITCAST_ORT_DEB_VERSION} from ${GAITCAST_ORT_DEB_URL} (SHA-256 checked) into ${DEST}")
  file(DOWNLOAD "${GAITCAST_ORT_DEB_URL}" "${_work}/libonnxruntime-dev.deb"
       EXPECTED_HASH SHA256=${GAITCAST_ORT_DEB_SHA256} TLS_VERIFY ON TIMEOUT 120 STATUS _status)
  list(GET _status 0 _code)
  if(_code EQUAL 0)
    file(ARCHIVE_EXTRACT INPUT "${_work}/libonnxruntime-dev.deb" DESTINATION "${_work}/deb")
    file(GLOB _data "${_work}/deb/data.tar.*")
    if(_data)
      file(ARCHIVE_EXTRACT INPUT "${_data}" DESTINATION "${_work}/data" PATTERNS "*.h")
    endif()
    file(GLOB _headers "${_work}/data/usr/include/onnxruntime/*.h")
    if(_headers)
      file(MAKE_DIRECTORY "${DEST}/include")
      file(COPY ${_headers} DESTINATION "${DEST}/include")
    else()
      string(APPEND _log "  ${GAITCAST_ORT_DEB_URL} has no usr/include/onnxruntime/*.h\n")
    endif()
  else()
    list(GET _status 1 _why)
    string(APPEND _log "  download of ${GAITCAST_ORT_DEB_URL} failed: ${_why}\n")
  endif()
  file(REMOVE_RECURSE "${_work}")

  if(NOT EXISTS "${DEST}/include/onnxruntime_cxx_api.h")
    find_program(_apt_get apt-get)
    find_program(_bash bash)
    if(_apt_get AND _bash)
      message(STATUS "gaitcast: fetching the ONNX Runtime headers with apt-get "
                     "(Debian trixie libonnxruntime-dev, scripts/fetch-ort-headers.sh) into ${DEST}")
      execute_process(COMMAND "${_bash}" "${PROJECT_SOURCE_DIR}/scripts/fetch-ort-headers.sh" "${DEST}"
                      RESULT_VARIABLE _rc OUTPUT_VARIABLE _out ERROR_VARIABLE _out)
      if(NOT _rc EQUAL 0)
        string(APPEND _log "  scripts/fetch-ort-headers.sh failed (${_rc}): ${_out}\n")
      endif()
    else()
      string(APPEND _log "  no apt-get here for the fallback (scripts/fetch-ort-headers.sh)\n")
    endif()
  endif()
  if(EXISTS "${DEST}/include/onnxruntime_cxx_api.h")
    message(STATUS "gaitcast: ONNX Runtime headers fetched into ${DEST}/include")
  endif()
  set(${LOG_VAR} "${_log}" PARENT_SCOPE)
endfunction()
