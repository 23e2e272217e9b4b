//! Enums named by a stable code: the one shape behind every closed vocabulary of the
//! store (narration sources, review states, channel groups, body positions) and the
//! command line (tokenizer variants).

/// Declares an enum whose variants each have a stable code, with
/// - `ALL`: every variant in declaration order (the canonical order of files and tables),
/// - `code()`: the variant's code, and `Display` writing it,
/// - `from_code()`: the variant of a code, trimmed and ASCII-case-insensitive,
/// - and, when a kind name follows the enum's name (`enum ReviewState: "review state"`),
///   `FromStr` through `from_code` whose error ([`crate::Error::UnknownName`]) names the
///   kind, the value and every code. Enums that also accept other spellings (body
///   positions by their display names) leave the kind out and write their own `FromStr`.
///
/// Attributes (derives, serde, docs) pass through to the enum and its variants.
///
/// ```
/// narrated_dataset::coded_enum! {
///     /// A traffic light.
///     #[derive(Clone, Copy, Debug, PartialEq, Eq)]
///     pub enum Light: "light" {
///         /// Stop.
///         Red = "red",
///         /// Go.
///         Green = "green",
///     }
/// }
/// assert_eq!(Light::ALL, [Light::Red, Light::Green]);
/// assert_eq!(" GREEN".parse::<Light>().unwrap(), Light::Green);
/// let err = "blue".parse::<Light>().unwrap_err().to_string();
/// assert!(err.contains("blue") && err.contains("red, green"), "{err}");
/// ```
#[macro_export]
macro_rules! coded_enum {
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident $(: $kind:literal)? {
            $( $(#[$vmeta:meta])* $variant:ident = $code:literal ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        $vis enum $name {
            $( $(#[$vmeta])* $variant ),+
        }

        impl $name {
            /// Every variant, in canonical (declaration) order.
            pub const ALL: [Self; [$($code),+].len()] = [$(Self::$variant),+];

            /// The stable code used in files, tables and on the command line.
            #[must_use]
            pub const fn code(self) -> &'static str {
                match self {
                    $(Self::$variant => $code),+
                }
            }

            /// The variant whose code is `code` (trimmed, ASCII case ignored).
            #[must_use]
            pub fn from_code(code: &str) -> Option<Self> {
                let code = code.trim();
                Self::ALL
                    .into_iter()
                    .find(|v| v.code().eq_ignore_ascii_case(code))
            }
        }

        impl ::std::fmt::Display for $name {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.code())
            }
        }

        $(
            impl ::std::str::FromStr for $name {
                type Err = $crate::Error;

                fn from_str(s: &str) -> ::std::result::Result<Self, $crate::Error> {
                    Self::from_code(s).ok_or_else(|| $crate::Error::UnknownName {
                        kind: $kind,
                        value: s.to_owned(),
                        expected: Self::ALL.map(Self::code).join(", "),
                    })
                }
            }
        )?
    };
}
