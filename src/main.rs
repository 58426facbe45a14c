//! The `binast` command: glue over the library. Parses arguments, calls, prints; errors are
//! printed with their cause chain and mapped to exit code 1 (usage errors: 2, from clap).

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    keep_freed_memory();
    match cli::run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            let mut said = err.to_string();
            eprintln!("binast: error: {said}");
            for cause in err.chain().skip(1) {
                // Library errors often repeat their source in their own message; print a
                // cause only when it adds something.
                let text = cause.to_string();
                if !said.contains(&text) {
                    eprintln!("  caused by: {text}");
                    said = text;
                }
            }
            ExitCode::FAILURE
        }
    }
}

/// Asks glibc to keep freed memory for reuse. A measurement allocates and frees its image
/// arrays (15.7 MB each for a 1400² warp) once per image. By default glibc hands blocks that
/// large back to the kernel (`mmap` above a threshold that adapts up to 32 MiB, and trimming
/// of the heap's free top beyond twice that), so each image faults every page of its arrays
/// in afresh: 17 % of `measure`'s time on one core (perf), and the lock the kernel takes for
/// it serialises threads. Blocks up to 32 MiB (glibc's limit for the setting) now come from
/// the heap and freed memory is never trimmed: a process holds its peak working set, which
/// it needed anyway. Other platforms' allocators keep their defaults. Returns whether both
/// settings took.
#[allow(unsafe_code)] // one FFI call; no safe wrapper of `mallopt` exists in a kept crate
fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: `mallopt` only sets allocator parameters; called before any thread starts.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    /// glibc accepts both settings (it refuses an mmap threshold above 32 MiB, for one).
    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn glibc_takes_both_allocator_settings() {
        assert!(super::keep_freed_memory());
    }
}
