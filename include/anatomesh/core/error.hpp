#pragma once
/// \file
/// Error hierarchy of anatomesh. Every message names the file or the parameter it is about and,
/// for parameters, the allowed range. Context is chained with `with_context` so that a failure deep
/// inside a reader surfaces as "while reading 'ct.nii.gz': truncated pixel data".

#include <stdexcept>
#include <string>

namespace anatomesh {

/// Base of all anatomesh errors. The CLI prints `anatomesh: error: <what()>` and exits with 1.
class Error : public std::runtime_error {
public:
  using std::runtime_error::runtime_error;
};

/// Input data is unusable: empty mask, NaN where a number is needed, seed outside the image.
class InputError : public Error {
public:
  using Error::Error;
};

/// A file exists but its content is not the format it claims (bad magic, truncated, corrupt).
class FormatError : public Error {
public:
  using Error::Error;
};

/// A parameter is outside its documented range or inconsistent with other parameters.
class ParameterError : public Error {
public:
  using Error::Error;
};

/// A combination of options that a command refuses: an option that the chosen method, force or
/// kind does not use, two options that exclude each other, one that needs another. The CLI
/// reports it as a usage error (exit code 2); a value outside its range stays a ParameterError.
class UsageError : public ParameterError {
public:
  using ParameterError::ParameterError;
};

/// A mesh does not have the topology an algorithm needs (non-manifold, open, wrong genus).
class TopologyError : public Error {
public:
  using Error::Error;
};

/// The operating system refused: missing file, permission, disk full, output exists.
class IoError : public Error {
public:
  using Error::Error;
};

/// Thrown from `Progress::check()` when the user asked to cancel.
class Cancelled : public Error {
public:
  Cancelled() : Error("cancelled") {}
};

/// A number for an error message, in its shortest exact form: 1e+06, 0.25, -3, nan, inf (where
/// std::to_string gives "1000000.000000" and "0.000000" for 1e-9).
std::string error_number(double v);

/// Rethrows the exception in flight with "context: " prepended, keeping its type.
/// Use as `catch (...) { rethrow_with_context("while reading '" + path + "'"); }`.
[[noreturn]] void rethrow_with_context(const std::string& context);

} // namespace anatomesh
