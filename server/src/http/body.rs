//! A deadline for a whole request body. tower-http's body timeout restarts after every
//! frame, so a client sending one byte every 29 s kept a request — and its places in the
//! in-flight limits — for as long as it liked; this one does not restart.

use std::pin::Pin;
use std::task::{Context, Poll};
use std::time::Duration;

use axum::body::{Body, Bytes};
use http_body::{Frame, SizeHint};

/// The error of a body that was not complete by its deadline.
#[derive(Debug)]
pub struct BodyDeadline(pub Duration);

impl std::fmt::Display for BodyDeadline {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "the request body was not complete within {:?}", self.0)
    }
}

impl std::error::Error for BodyDeadline {}

/// `inner`, failing with [`BodyDeadline`] once `limit` has passed since it was made.
pub struct DeadlineBody {
    inner: Body,
    limit: Duration,
    deadline: Pin<Box<tokio::time::Sleep>>,
}

impl DeadlineBody {
    pub fn new(inner: Body, limit: Duration) -> DeadlineBody {
        DeadlineBody {
            inner,
            limit,
            deadline: Box::pin(tokio::time::sleep(limit)),
        }
    }
}

impl http_body::Body for DeadlineBody {
    type Data = Bytes;
    type Error = axum::BoxError;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, axum::BoxError>>> {
        let this = &mut *self;
        if let Poll::Ready(frame) = Pin::new(&mut this.inner).poll_frame(cx) {
            return Poll::Ready(frame.map(|f| f.map_err(Into::into)));
        }
        match this.deadline.as_mut().poll(cx) {
            Poll::Ready(()) => Poll::Ready(Some(Err(Box::new(BodyDeadline(this.limit))))),
            Poll::Pending => Poll::Pending,
        }
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

/// Middleware: every request body gets [`super::Limits::body_total`] from the moment its
/// headers were read.
pub async fn with_deadline(
    axum::extract::State(limit): axum::extract::State<Duration>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    let req = req.map(|body| Body::new(DeadlineBody::new(body, limit)));
    next.run(req).await
}

#[cfg(test)]
mod tests {
    use super::*;
    use http_body_util::BodyExt;

    /// A body fed from a channel, as a slow client's would arrive.
    fn trickle() -> (tokio::sync::mpsc::Sender<Result<Bytes, std::io::Error>>, Body) {
        let (tx, mut rx) = tokio::sync::mpsc::channel(1);
        let stream = futures_util::stream::poll_fn(move |cx| rx.poll_recv(cx));
        (tx, Body::from_stream(stream))
    }

    #[tokio::test]
    async fn a_body_that_keeps_trickling_fails_at_the_deadline() {
        let (tx, body) = trickle();
        let body = DeadlineBody::new(body, Duration::from_millis(300));
        let sender = tokio::spawn(async move {
            // A byte every 50 ms: each well within a per-frame timeout, never complete.
            loop {
                tokio::time::sleep(Duration::from_millis(50)).await;
                if tx.send(Ok(Bytes::from_static(b"x"))).await.is_err() {
                    return;
                }
            }
        });
        let Err(e) = body.collect().await else {
            panic!("the deadline fails the body")
        };
        assert!(e.is::<BodyDeadline>(), "{e}");
        sender.abort();
    }

    #[tokio::test]
    async fn a_body_complete_in_time_is_untouched() {
        let (tx, body) = trickle();
        let body = DeadlineBody::new(body, Duration::from_secs(30));
        tokio::spawn(async move {
            for part in ["wh", "ole"] {
                tx.send(Ok(Bytes::from_static(part.as_bytes()))).await.unwrap();
            }
        });
        assert_eq!(body.collect().await.unwrap().to_bytes(), Bytes::from_static(b"whole"));
    }
}
