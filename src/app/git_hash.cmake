# Run at every build (the banyan_git_hash target): the commit being built, with "-dirty" when
# the tree differs from it, into generated/git_hash.h, rewritten only when it changes, so that
# `banyan --version` and every snapshot name the code that was compiled, not the commit of the
# last `cmake` configure. Inputs: SOURCE_DIR, OUTPUT.
execute_process(COMMAND git rev-parse --short=12 HEAD
  WORKING_DIRECTORY ${SOURCE_DIR} OUTPUT_VARIABLE hash
  OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET RESULT_VARIABLE failed)
if(failed OR NOT hash)
  set(hash "unknown")
else()
  execute_process(COMMAND git diff --quiet HEAD --
    WORKING_DIRECTORY ${SOURCE_DIR} RESULT_VARIABLE dirty ERROR_QUIET)
  if(dirty)
    set(hash "${hash}-dirty")
  endif()
endif()
file(WRITE ${OUTPUT}.new "// Generated at build time by src/app/git_hash.cmake.\n#pragma once\n#define BANYAN_GIT_HASH \"${hash}\"\n")
file(COPY_FILE ${OUTPUT}.new ${OUTPUT} ONLY_IF_DIFFERENT)
file(REMOVE ${OUTPUT}.new)
