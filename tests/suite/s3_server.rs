//! An S3-protocol server for tests: moto's standalone server (`pip install
//! "moto[server]"`, which `.ci/run` installs) on a free port of 127.0.0.1, started by the
//! test and stopped when dropped, and the helpers that fill a bucket from a folder. binast
//! talks to it through the same `object_store` client it would use against Amazon S3.
//!
//! Shared by binast's suite (`store.rs`) and by `ballista/tests/cluster.rs`, which includes
//! this file by path.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use object_store::aws::AmazonS3Builder;
use object_store::path::Path as StorePath;
use object_store::{ObjectStore, ObjectStoreExt, PutPayload};

/// An S3 server on a free local port, stopped when dropped.
pub struct S3Server {
    child: Child,
    port: u16,
}

impl S3Server {
    /// Starts moto's server; fails (never skips) when it is not installed, since `.ci/run`
    /// installs it and a skipped test proves nothing.
    pub fn start() -> S3Server {
        let port = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let child = Command::new("python3")
            .args([
                "-m",
                "moto.server",
                "-H",
                "127.0.0.1",
                "-p",
                &port.to_string(),
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("python3 not found: the object-store tests need moto's S3 server");
        let mut server = S3Server { child, port };
        let t0 = Instant::now();
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            if let Ok(Some(status)) = server.child.try_wait() {
                panic!(
                    "moto's S3 server exited ({status}): install it with `python3 -m pip install \"moto[server]\"`"
                );
            }
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "S3 server did not start"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        server
    }

    pub fn endpoint(&self) -> String {
        format!("http://127.0.0.1:{}", self.port)
    }

    /// Creates a bucket (the S3 `CreateBucket` call, unsigned: the server does not check).
    /// The server accepts connections a moment before it answers them (a reset was seen
    /// under load), so the call is retried for up to 10 s before the test fails.
    pub fn create_bucket(&self, name: &str) {
        let once = || -> std::io::Result<String> {
            let mut s = TcpStream::connect(("127.0.0.1", self.port))?;
            write!(
                s,
                "PUT /{name} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n",
                self.port
            )?;
            let mut reply = String::new();
            s.read_to_string(&mut reply)?;
            Ok(reply)
        };
        let t0 = Instant::now();
        let reply = loop {
            match once() {
                Ok(r) if r.starts_with("HTTP/1.1 200") => break r,
                other if t0.elapsed() > Duration::from_secs(10) => {
                    panic!("CreateBucket {name}: {other:?}")
                }
                _ => std::thread::sleep(Duration::from_millis(200)),
            }
        };
        assert!(reply.starts_with("HTTP/1.1 200"), "CreateBucket: {reply}");
    }

    /// The client configuration, as a user sets it: the standard AWS variables.
    pub fn env(&self) -> Vec<(&'static str, String)> {
        vec![
            ("AWS_ENDPOINT", self.endpoint()),
            ("AWS_ALLOW_HTTP", "true".into()),
            ("AWS_ACCESS_KEY_ID", "binast-test".into()),
            ("AWS_SECRET_ACCESS_KEY", "binast-test".into()),
            ("AWS_REGION", "us-east-1".into()),
        ]
    }

    pub fn store(&self, bucket: &str) -> Arc<dyn ObjectStore> {
        Arc::new(
            AmazonS3Builder::new()
                .with_endpoint(self.endpoint())
                .with_allow_http(true)
                .with_bucket_name(bucket)
                .with_access_key_id("binast-test")
                .with_secret_access_key("binast-test")
                .with_region("us-east-1")
                .build()
                .unwrap(),
        )
    }
}

impl Drop for S3Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Every file below `dir`, relative, `/`-separated, in name order.
pub fn files(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap();
                out.push(rel.to_string_lossy().replace('\\', "/"));
            }
        }
    }
    out.sort();
    out
}

/// Copies a folder's files to `prefix/` of the store.
pub fn upload(store: &Arc<dyn ObjectStore>, dir: &Path, prefix: &str) -> usize {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let names = files(dir);
    rt.block_on(async {
        for rel in &names {
            let bytes = std::fs::read(dir.join(rel)).unwrap();
            let key = StorePath::from(format!("{prefix}/{rel}"));
            store.put(&key, PutPayload::from(bytes)).await.unwrap();
        }
    });
    names.len()
}
