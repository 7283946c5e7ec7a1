/* orthofuse_sample_c FLIGHT OUT: a batch run through the C API. */
#include <orthofuse/orthofuse_c.h>
#include <stdio.h>

int main(int argc, char** argv) {
  if (argc != 3) {
    fprintf(stderr, "usage: orthofuse_sample_c FLIGHT OUT\n");
    return 2;
  }
  orthofuse_pipeline* p = orthofuse_pipeline_create();
  if (p == NULL) return 1;
  orthofuse_result r;
  int code = 1;
  if (orthofuse_set_threads(p, 0) != ORTHOFUSE_OK || orthofuse_run(p, argv[1], argv[2]) != ORTHOFUSE_OK) {
    fprintf(stderr, "orthofuse: %s\n", orthofuse_last_error(p));
  } else if (orthofuse_get_result(p, &r) == ORTHOFUSE_OK) {
    printf("orthofuse %s (C API): %zu of %zu frames registered, ortho %s\n", orthofuse_version(),
           r.num_registered, r.num_frames, r.ortho_path);
    code = r.ortho_path[0] != '\0' ? 0 : 1;
  }
  orthofuse_pipeline_destroy(p);
  return code;
}
